"""Others' text printed literally: what a caster, a receiver, a CAN log or a DBC says reaches the terminal as text.

A mountpoint name, a python-can error or a DBC unit could hold ESC sequences (``\\x1b[31m``, a cursor move,
a title change), carriage returns that overwrite a line, bidi controls that reorder it, or rich markup
(``[bold]``, ``[link=...]``) that rich would interpret. Every command prints such text through one of:

* :func:`shown` -- control characters written as escapes (``\\x1b``, ``\\r``, ``\\u202e``), for text printed
  without markup (``env.info``, rich ``Text``);
* :func:`markup` -- the same, and rich markup escaped, for text inside a markup string;
* :func:`cell` -- a rich ``Text`` of :func:`shown` text, for a table cell (rich reads a plain string cell as
  markup).
"""

from __future__ import annotations

import re
from typing import Any

# C0 controls, DEL, C1 controls, and the bidi embeddings, overrides and isolates (U+202A-202E, U+2066-2069)
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


def _escape_one(match: re.Match[str]) -> str:
    code = ord(match.group())
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def shown(text: object) -> str:
    """``text`` with every control character written as an escape (``\\x1b``, ``\\n``); the rest unchanged."""
    return _CONTROL.sub(_escape_one, str(text))


def markup(text: object) -> str:
    """:func:`shown` text with rich markup escaped, to put inside a string printed with ``markup=True``."""
    from rich.markup import escape

    return escape(shown(text))


def cell(text: object, style: str = "") -> Any:
    """A rich ``Text`` of :func:`shown` text (never read as markup), for a table cell or a title."""
    from rich.text import Text

    return Text(shown(text), style=style)
