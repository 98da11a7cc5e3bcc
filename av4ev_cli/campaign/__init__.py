"""Campaigns: the runs of a matrix (tracks x fault scenarios x a grid of drive config values x seeds), each a
headless ``drive`` in the simulator through the session code ``av4ev drive`` uses, on local worker processes or
a Dask cluster (docs/campaign.md). This package sits above ``session/`` and below ``cli/``.

:mod:`.spec` the spec file, :mod:`.runs` the matrix and one run, :mod:`.executors` who runs them,
:mod:`.summary` the summary and the worst runs, :mod:`.outputs` the files, :mod:`.campaign` the whole.
"""
