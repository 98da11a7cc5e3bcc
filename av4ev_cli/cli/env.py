"""The environment a command runs in: streams, terminal or not, folders.

Commands never reach for ``sys.stdout`` or the cwd themselves; they use the
current :class:`Environment`, which tests replace with :func:`use_env`.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import typer

from av4ev_cli.jsonsafe import finite_json
from av4ev_cli.resources import Kind, SearchPath

if TYPE_CHECKING:
    from rich.console import Console


def _default_config_dir() -> Path:
    override = os.environ.get("AV4EV_CONFIG_DIR")
    return Path(override) if override else Path(typer.get_app_dir("av4ev"))


@dataclass
class Environment:
    """Streams and folders of one run. ``stdout`` carries data only; humans read stderr."""

    stdout: TextIO | None = None  # None: sys.stdout at the time of writing
    stderr: TextIO | None = None
    cwd: Path | None = None
    config_dir: Path = field(default_factory=_default_config_dir)
    stderr_isatty: bool | None = None

    @property
    def out(self) -> TextIO:
        return self.stdout or sys.stdout

    @property
    def err_stream(self) -> TextIO:
        return self.stderr or sys.stderr

    @property
    def is_terminal(self) -> bool:
        if self.stderr_isatty is not None:
            return self.stderr_isatty
        try:
            return self.err_stream.isatty()
        except (AttributeError, ValueError):
            return False

    @property
    def console(self) -> Console:
        """Rich console on stderr for everything meant for people."""
        from rich.console import Console  # imported when first needed: --version stays instant

        return Console(file=self.err_stream, force_terminal=self.is_terminal or None, highlight=False,
                       soft_wrap=not self.is_terminal)

    def search(self, kind: Kind) -> SearchPath:
        return SearchPath.default(kind, self.cwd or Path.cwd(), self.config_dir)

    def print_json(self, obj: dict[str, Any]) -> None:
        """Exactly one JSON object, one line, on stdout. NaN/inf become null."""
        self.out.write(json.dumps(finite_json(obj), sort_keys=False) + "\n")
        self.out.flush()

    def warn(self, message: str) -> None:
        from rich.markup import escape

        self.console.print(f"[yellow]warning:[/yellow] {escape(message)}", markup=True, highlight=False)

    def info(self, message: str) -> None:
        self.console.print(message, markup=False, highlight=False)

    @contextlib.contextmanager
    def status(self, message: str) -> Iterator[None]:
        """A spinner with ``message`` on stderr while the block runs (terminal only)."""
        if not self.is_terminal:
            yield
            return
        with self.console.status(message):
            yield

    @contextlib.contextmanager
    def progress(self, description: str, total: float | None = None) -> Iterator[Any]:
        """A rich progress bar on a terminal; a do-nothing stand-in in pipes.

        Yields an object with ``advance(n=1)``.
        """
        if not self.is_terminal:
            yield _NoProgress()
            return
        from rich.progress import BarColumn, Progress, TimeElapsedColumn

        with Progress("[progress.description]{task.description}", BarColumn(), TimeElapsedColumn(),
                      console=self.console, transient=True) as prog:
            task = prog.add_task(description, total=total)
            yield _Bar(prog, task)


class _NoProgress:
    def advance(self, n: float = 1) -> None:
        pass


class _Bar:
    def __init__(self, prog: Any, task: Any) -> None:
        self._prog, self._task = prog, task

    def advance(self, n: float = 1) -> None:
        self._prog.advance(self._task, n)


_current = Environment()


def get_env() -> Environment:
    return _current


@contextlib.contextmanager
def use_env(env: Environment) -> Iterator[Environment]:
    """Run with ``env`` as the current environment (tests)."""
    global _current
    old, _current = _current, env
    try:
        yield env
    finally:
        _current = old
