"""Read an input file whole, or fail with one line naming it.

TODO(lead): replace with ``av4ev_cli.files.read_input_bytes`` when the file layer's helper lands.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from av4ev_cli.errors import InputError


def read_input_bytes(path: Path | str, what: str, max_bytes: int) -> bytes:
    """The bytes of ``path``; InputError (``where`` = the path) if it is missing, not a regular file,
    larger than ``max_bytes`` or cannot be read (permissions, I/O error)."""
    path = Path(path)
    where = str(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(f"file not found, expected {what}", where) from None
    except OSError as exc:
        raise InputError(f"cannot read {what}: {exc.strerror or exc}", where) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"is a folder, expected {what}", where)
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"is not a regular file, expected {what}", where)
    if st.st_size > max_bytes:
        raise InputError(f"is {st.st_size} bytes, more than the {max_bytes} allowed for {what}", where)
    try:
        with path.open("rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read {what}: {exc.strerror or exc}", where) from None
    if len(data) > max_bytes:
        raise InputError(f"is more than the {max_bytes} bytes allowed for {what}", where)
    return data
