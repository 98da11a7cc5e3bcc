"""The environment a command runs in: streams, terminal or not, folders.

Commands never reach for ``sys.stdin``, ``sys.stdout``, ``input()`` or the cwd themselves; they use
the current :class:`Environment` (:meth:`Environment.ask` for a prompt, :attr:`Environment.in_stream`
for keys), which tests replace with :func:`use_env`.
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
    """Streams and folders of one run. ``stdout`` carries data only; humans read stderr and answer on stdin."""

    stdout: TextIO | None = None  # None: sys.stdout at the time of writing
    stderr: TextIO | None = None
    cwd: Path | None = None
    config_dir: Path = field(default_factory=_default_config_dir)
    stderr_isatty: bool | None = None
    stdin: TextIO | None = None  # None: sys.stdin at the time of reading
    stdin_isatty: bool | None = None  # None: ask the stream

    @property
    def out(self) -> TextIO:
        return self.stdout or sys.stdout

    @property
    def err_stream(self) -> TextIO:
        return self.stderr or sys.stderr

    @property
    def is_terminal(self) -> bool:
        """Whether people read stderr at a terminal (live views, spinners, colours)."""
        return _isatty(self.err_stream, self.stderr_isatty)

    @property
    def in_stream(self) -> TextIO:
        return self.stdin or sys.stdin

    @property
    def stdin_is_terminal(self) -> bool:
        """Whether someone can answer a prompt (stdin is a terminal)."""
        return _isatty(self.in_stream, self.stdin_isatty)

    def ask(self, prompt: str, *, secret: bool = False) -> str:
        """One line typed after ``prompt`` (shown on stderr, rich markup allowed), without its newline;
        "" at the end of input. ``secret``: not echoed (read from the terminal itself, as getpass does)."""
        if secret and self.stdin is None:
            return self.console.input(prompt, password=True)
        return self.console.input(prompt, stream=self.in_stream).rstrip("\r\n")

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


def _isatty(stream: TextIO, override: bool | None) -> bool:
    if override is not None:
        return override
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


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
