"""GNSS input for ``av4ev record-waypoints``: fixes, the NMEA stream parser, sources, the recorder.

Nothing here prints or imports typer/rich; the CLI module renders what these return.
"""
