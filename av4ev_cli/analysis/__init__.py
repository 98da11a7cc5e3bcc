"""Lap and sector analysis of runs (``av4ev laps``, docs/laps.md): drive logs and GNSS recordings read into
one trace (:mod:`.runs`), split into laps by drive's own lap rule (:mod:`.lap_table`), delta time against a
reference, theoretical best, comparison of runs, and the CSV and plot outputs (:mod:`.outputs`, :mod:`.plot`).
"""
