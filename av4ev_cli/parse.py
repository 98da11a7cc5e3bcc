"""The one set of parsers for the short number texts a user types: ``A,B`` tuples, ``A,B A,B ...``
point lists and ``WxH`` sizes.

Each refuses garbage, a wrong count, NaN and infinity with one :class:`InputError` line naming
``where`` (the caller's word for the value: a parameter in the core, the flag in a command).
No numpy here, so a command can import this at its top without slowing ``av4ev --help``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from av4ev_cli.errors import InputError


def _counts(counts: Sequence[int]) -> str:
    """``(4, 5, 8)`` -> ``"4, 5 or 8"``."""
    words = [str(n) for n in counts]
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} or {words[-1]}"


def numbers(text: str, where: str, form: str, counts: Sequence[int] = (2,), sep: str = ",") -> tuple[float, ...]:
    """``"A,B[,C...]"`` -> finite floats, as many as one of ``counts``.

    ``form`` is what the user should type (``"X,Y"``, ``"LAT,LON[,ALT]"``), quoted in the message;
    ``sep`` the separator (``":"`` for ranges). Spaces around each number are allowed.
    """
    parts = [p.strip() for p in str(text).split(sep)]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(f"expected {form} (numbers), got {text!r}", where) from None
    if len(vals) not in counts:
        raise InputError(f"expected {form} ({_counts(counts)} numbers), got {text!r}", where)
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"expected {form} (finite numbers), got {text!r}", where)
    return vals


def pair(text: str, where: str, form: str = "X,Y") -> tuple[float, float]:
    """``"A,B"`` -> two finite floats."""
    a, b = numbers(text, where, form)
    return a, b


def points(text: str, where: str, form: str = "A,B") -> list[tuple[float, float]]:
    """``"A,B A,B ..."`` (points apart by spaces or ``;``) -> a list of finite (a, b)."""
    tokens = str(text).replace(";", " ").split()
    if not tokens:
        raise InputError(f"no points given, expected '{form} {form} ...'", where)
    out = []
    for i, tok in enumerate(tokens, start=1):
        try:
            out.append(pair(tok, where, form))
        except InputError as exc:
            raise InputError(f"point {i}: {exc.detail}", where) from None
    return out


def size(text: str, where: str, form: str = "WIDTHxHEIGHT in pixels", example: str = "640x360",
         least: int = 1, most: int = 20000) -> tuple[int, int]:
    """``"WxH"`` -> (w, h), whole numbers from ``least`` to ``most`` each (``x`` or ``X`` between)."""
    parts = str(text).strip().lower().split("x")
    try:
        if len(parts) != 2:
            raise ValueError
        w, h = int(parts[0]), int(parts[1])
    except ValueError:
        raise InputError(f"expected {form} such as {example}, got {text!r}", where) from None
    if not (least <= w <= most and least <= h <= most):
        raise InputError(f"expected {form} from {least}x{least} to {most}x{most}, got {text!r}", where)
    return w, h
