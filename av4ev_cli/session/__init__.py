"""Sessions: a run built from what was asked (files, race line, backend, log), with no terminal.

``av4ev drive`` parses its options into a :class:`~av4ev_cli.session.drive_request.DriveRequest` and lets
:func:`~av4ev_cli.session.drive_session.build_drive_session` build the run; a headless caller (a campaign of
simulated runs) does the same without a terminal. This package sits above ``sim/``, ``drive/`` and
``preflight/`` and below ``cli/``.
"""
