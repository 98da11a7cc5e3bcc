"""The one YAML loader: read and validate with pydantic, and update keys in place.

Every file the project reads (tracks, vehicles, calibrations) goes through
:func:`load_model`. A validation failure becomes an :class:`InputError` whose
message is one line naming the file, the field path and what was wrong, e.g.
``tracks/x.yaml: centerline[12].w_left: must be > 0, got -1.0``.

Files are read with PyYAML's C parser and a small node builder of our own for the
common scalars (a 4,000-line track file loads in about 25 ms; PyYAML's own
constructor takes 40 ms and ruamel.yaml 0.7-0.8 s), with duplicate keys refused;
:func:`update_yaml` re-reads with ruamel.yaml in round-trip mode so that it can
change a few keys and keep the comments people wrote by hand.
"""

from __future__ import annotations

import io
import math
import re
from pathlib import Path
from typing import Any, TypeVar

import yaml as pyyaml
from pydantic import BaseModel, ValidationError

from av4ev_cli.errors import InputError
from av4ev_cli.files import atomic_write_text, read_input_text

M = TypeVar("M", bound=BaseModel)

MAX_FILE_BYTES = 64 * 1024 * 1024  # refuse absurdly large config files


def _yaml() -> Any:
    from ruamel.yaml import YAML

    y = YAML(typ="rt")
    y.preserve_quotes = True
    y.width = 4096
    return y


class _FastLoader(getattr(pyyaml, "CSafeLoader", pyyaml.SafeLoader)):  # type: ignore[misc]
    """PyYAML safe loader (C parser when available) that refuses duplicate keys."""


_STR_TAG = "tag:yaml.org,2002:str"


def _mapping_without_duplicates(loader: Any, node: Any) -> dict:
    seen: set = set()
    for key_node, _ in node.value:
        # A plain text key (every key in av4ev files) needs no building.
        key = key_node.value if key_node.tag == _STR_TAG else loader.construct_object(key_node, deep=True)
        try:
            dup = key in seen
            seen.add(key)
        except TypeError:  # unhashable key: construct_mapping reports it
            break
        if dup:
            raise pyyaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
    return loader.construct_mapping(node, deep=True)


_FastLoader.add_constructor("tag:yaml.org,2002:map", _mapping_without_duplicates)
# YAML 1.2 floats: PyYAML's 1.1 rule needs a dot, so ``1e-05`` (Python's own repr) was a string.
_FastLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _check_file(path: Path) -> str:
    """The text of a YAML file, or InputError (missing, folder, huge, binary, not UTF-8)."""
    return read_input_text(path, "a YAML file", MAX_FILE_BYTES)


def _yaml_error(exc: Exception, where: str) -> InputError:
    mark = getattr(exc, "problem_mark", None)
    line = f"line {mark.line + 1}: " if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    if "tab" in problem or "\\t" in problem:
        problem += " (YAML indents with spaces only; replace the tab)"
    return InputError(f"invalid YAML: {line}{problem}", where)


def _refuse_aliases(text: str, where: str) -> None:
    """InputError if the document uses anchors/aliases (``&a`` / ``*a``).

    No av4ev file needs them, and nested aliases expand exponentially (a "billion laughs"
    document of a few hundred bytes would take minutes to validate). Only documents that
    contain ``&`` or ``*`` at all are scanned, so ordinary files pay nothing.
    """
    if "&" not in text and "*" not in text:
        return
    for event in pyyaml.parse(text, Loader=_FastLoader):
        if isinstance(event, pyyaml.AliasEvent) or getattr(event, "anchor", None):
            line = f"line {event.start_mark.line + 1}: " if event.start_mark is not None else ""
            raise InputError(f"invalid YAML: {line}anchors and aliases (&name, *name) "
                             "are not allowed in av4ev files", where)


def _parse_text(text: str, where: str, load: Any, errors: tuple[type[Exception], ...]) -> Any:
    try:
        _refuse_aliases(text, where)
        data = load(text)
    except errors as exc:
        raise _yaml_error(exc, where) from None
    except (RecursionError, ValueError, TypeError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"invalid YAML: {exc}", where) from None
    if data is None:
        raise InputError("file is empty, expected a YAML mapping", where)
    return data


def _parse(path: Path, load: Any, errors: tuple[type[Exception], ...]) -> Any:
    return _parse_text(_check_file(path), str(path), load, errors)


_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"
_SEQ_TAG = "tag:yaml.org,2002:seq"
_MAP_TAG = "tag:yaml.org,2002:map"
_PLAIN_INT = re.compile(r"-?(?:0|[1-9][0-9]*)")


def _build(node: Any, loader: Any) -> Any:
    """Plain Python data from a composed node; the common scalars without PyYAML's constructor.

    Same answers as ``loader.construct_object`` (a track file is thousands of plain floats,
    and the generic constructor spends most of a file's load time on them); any tag or
    form not handled here (``.inf``, ``0x1f``, timestamps, merge keys) goes to the loader.
    """
    tag = node.tag
    if isinstance(node, pyyaml.ScalarNode):
        if tag == _STR_TAG:
            return node.value
        if tag == _FLOAT_TAG:
            try:
                return float(node.value)
            except ValueError:  # .inf, .nan, 1:30.5 (sexagesimal)
                return loader.construct_object(node, deep=True)
        if tag == _INT_TAG and _PLAIN_INT.fullmatch(node.value):
            return int(node.value)
    elif isinstance(node, pyyaml.SequenceNode) and tag == _SEQ_TAG:
        return [_build(item, loader) for item in node.value]
    elif (isinstance(node, pyyaml.MappingNode) and tag == _MAP_TAG
          and all(isinstance(k, pyyaml.ScalarNode) and k.tag == _STR_TAG for k, _ in node.value)):
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            key = key_node.value
            if key in out:
                raise pyyaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark)
            out[key] = _build(value_node, loader)
        return out
    return loader.construct_object(node, deep=True)


def _fast_load(text: str) -> Any:
    loader = _FastLoader(text)
    try:
        node = loader.get_single_node()
        return None if node is None else _build(node, loader)
    finally:
        loader.dispose()


def read_yaml(path: Path) -> Any:
    """Parse a YAML file to plain dicts/lists/scalars. Raises InputError on any problem."""
    return _parse(path, _fast_load, (pyyaml.YAMLError,))


def compose_yaml(text: str, where: str) -> Any:
    """The node tree of a YAML document (positions of keys and values), InputError if invalid."""
    return _parse_text(text, where, lambda t: pyyaml.compose(t, Loader=_FastLoader), (pyyaml.YAMLError,))


def read_yaml_roundtrip(path: Path) -> Any:
    """Parse a YAML file keeping comments and order (ruamel round trip), for updates."""
    from ruamel.yaml.error import YAMLError

    return _parse(path, _yaml().load, (YAMLError,))


def _loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _fmt_value(value: Any) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 40 else text[:37] + "..."


def format_validation_error(exc: ValidationError) -> str:
    """One line ``field.path: what was wrong`` for the first error of a ValidationError."""
    err = exc.errors(include_url=False)[0]
    loc = _loc(tuple(err.get("loc", ())))
    kind = err.get("type", "")
    ctx = err.get("ctx") or {}
    got = err.get("input")
    if kind == "missing":
        msg = "required field is missing"
    elif kind == "extra_forbidden":
        msg = "unknown field (check the spelling; see docs/files.md)"
    elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values()), "?")
        bound = f"{bound:g}" if isinstance(bound, (int, float)) else bound
        msg = f"must be {op} {bound}, got {_fmt_value(got)}"
    elif kind == "finite_number":
        msg = f"must be a finite number, got {_fmt_value(got)}"
    elif kind in ("float_parsing", "float_type", "int_parsing", "int_type", "int_from_float"):
        msg = f"must be a number, got {_fmt_value(got)}"
    elif kind in ("list_type", "tuple_type"):
        msg = f"must be a list, got {type(got).__name__}"
    elif kind in ("model_type", "model_attributes_type", "dict_type"):
        msg = f"must be a mapping, got {type(got).__name__}"
    elif kind in ("string_type",):
        msg = f"must be text, got {_fmt_value(got)}"
    elif kind in ("bool_type", "bool_parsing"):
        msg = f"must be true or false, got {_fmt_value(got)}"
    elif kind == "literal_error":
        msg = f"must be one of {ctx.get('expected', '?')}, got {_fmt_value(got)}"
    elif kind in ("too_short", "too_long"):
        msg = err.get("msg", kind).replace("List should", "must").replace("Tuple should", "must")
        msg = msg[0].lower() + msg[1:]
    elif kind == "value_error":
        msg = str(ctx.get("error", err.get("msg", "")))
        sub = re.match(r"^([a-z_]+): (.*)$", msg)
        if sub and err.get("loc"):  # a field inside the value (origin's lat): name it in the path
            return f"{loc}.{sub.group(1)}: {sub.group(2)}"
    else:
        msg = err.get("msg", kind)
        msg = msg[0].lower() + msg[1:] if msg else kind
    return f"{loc}: {msg}" if err.get("loc") else msg


def validate(model: type[M], data: Any, where: str) -> M:
    """Validate plain data against a pydantic model; InputError on failure."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(exc), where) from None
    except RecursionError:
        raise InputError("structure nested too deeply", where) from None


def load_model(model: type[M], path: Path) -> M:
    """Read ``path`` as YAML and validate it against ``model``."""
    return validate(model, read_yaml(path), str(path))


def validate_text(model: type[M], text: str, where: str) -> M:
    """Parse YAML ``text`` and validate it against ``model`` (``where`` names it in errors)."""
    return validate(model, _parse_text(text, where, _fast_load, (pyyaml.YAMLError,)), where)


def dump_yaml(data: Any) -> str:
    """Serialise data (plain or round-trip) to YAML text."""
    buf = io.StringIO()
    _yaml().dump(data, buf)
    return buf.getvalue()


def update_yaml(path: Path, updates: dict[str, Any]) -> None:
    """Set top-level keys of an existing YAML file, keeping comments and everything else."""
    data = read_yaml_roundtrip(path)
    if not isinstance(data, dict):
        raise InputError("top level must be a mapping", str(path))
    for key, value in updates.items():
        data[key] = value
    atomic_write_text(path, dump_yaml(data))
