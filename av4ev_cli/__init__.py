"""av4ev: track-day toolkit for the AV4EV autonomous electric go-kart.

The package is a core library (tracks, vehicle, geo, ...) that knows nothing of
the terminal, with thin typer/rich command modules in :mod:`av4ev_cli.cli`.
"""

__version__ = "0.1.0"
