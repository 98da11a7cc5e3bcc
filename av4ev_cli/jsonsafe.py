"""Values ready for JSON: the one scrubber of ``--json`` output and the JSON channels of the logs."""

from __future__ import annotations

import math
import numbers
from pathlib import PurePath
from typing import Any


def finite_json(obj: Any) -> Any:
    """``obj`` ready for ``json.dumps``: NaN and inf become None (null), numpy scalars plain numbers
    and bools, tuples lists, paths text, keys strings (nested dicts and lists too)."""
    if isinstance(obj, float):  # numpy's float64 too
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, dict):
        return {str(k): finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    if isinstance(obj, numbers.Integral):  # numpy integers (numpy's bool is not one)
        return int(obj)
    if isinstance(obj, numbers.Real):  # numpy float32, float16
        return finite_json(float(obj))
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, (set, frozenset)):
        return [finite_json(v) for v in sorted(obj, key=repr)]
    tolist = getattr(obj, "tolist", None)  # numpy arrays (and numpy scalars: their plain value)
    if callable(tolist):
        return finite_json(tolist())
    item = getattr(obj, "item", None)
    if callable(item):
        return finite_json(item())
    return obj
