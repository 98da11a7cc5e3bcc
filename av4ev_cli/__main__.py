"""``python -m av4ev_cli`` runs the ``av4ev`` command."""

import sys

from av4ev_cli.cli.app import main

sys.exit(main())
