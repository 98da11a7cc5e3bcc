"""The ``av4ev`` command: thin typer/rich modules over the core, one per command."""
