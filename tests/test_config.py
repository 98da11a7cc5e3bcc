"""The one YAML loader: its fast node builder gives PyYAML's answers, and refuses what it refused."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from av4ev_cli import config
from av4ev_cli.errors import InputError

REPO = Path(__file__).resolve().parents[1]


def _pyyaml(text: str):
    """What PyYAML's own constructor makes of ``text`` with the same loader (resolvers, dup check)."""
    return yaml.load(text, Loader=config._FastLoader)  # noqa: S506


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("path", sorted(
    p.relative_to(REPO).as_posix() for d in ("tracks", "calibrations", "configs", "av4ev_cli")
    for p in (REPO / d).rglob("*.yaml")))
def test_every_shipped_file_reads_as_pyyaml_reads_it(path):
    text = (REPO / path).read_text()
    assert _same(config._fast_load(text), _pyyaml(text))


SCALARS = [
    "1.5", "-0.25", "1e-05", "+3.0", "1_000.5", ".inf", "-.inf", ".nan", "190:20:30.15",
    "0", "-7", "012", "0x1f", "0o17", "0b101", "1_000", "+5", "true", "False", "no", "~", "null",
    "'1.5'", '"0x1f"', "2021-06-01", "text", "x: y",
]


@pytest.mark.parametrize("scalar", SCALARS)
def test_scalar_forms_match_pyyaml(scalar):
    text = f"a: {scalar}\nb: [{scalar}]\n" if scalar != "x: y" else "a: {x: y}\n"
    assert _same(config._fast_load(text), _pyyaml(text))


def test_other_tags_and_keys_fall_back_to_pyyaml():
    for text in ("1: a\n2: b\n", "t: !!binary aGVsbG8=\n", "d: 2021-06-01 12:00:00\n"):
        assert _same(config._fast_load(text), _pyyaml(text))
    for text, why in (("? [1, 2]\n: pair\n", "unhashable key"), ("<<: {a: 1}\nb: 2\n", "merge")):
        for load in (config._fast_load, _pyyaml):
            with pytest.raises(yaml.constructor.ConstructorError, match=why):
                load(text)


@pytest.mark.parametrize("text", ["a: 1\na: 2\n", "m: {x: 1, x: 2}\n", "- {k: 1}\n- {k: 1, k: 3}\n"])
def test_duplicate_keys_refused_with_line(tmp_path, text):
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=r"invalid YAML: line \d+: duplicate key 'a'|duplicate key '[xk]'"):
        config.read_yaml(path)


def test_empty_document_is_an_error(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("# nothing here\n")
    with pytest.raises(InputError, match="file is empty"):
        config.read_yaml(path)


_keys = st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), min_size=1, max_size=8)
_leaves = (st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**20, 10**20) | st.booleans()
           | st.none() | st.text(max_size=12))
_docs = st.recursive(_leaves, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_keys, inner, max_size=4),
                     max_leaves=25)


@settings(max_examples=200, deadline=None)
@given(doc=_docs, flow=st.booleans())
def test_any_dumped_document_reads_back_as_pyyaml_reads_it(doc, flow):
    text = yaml.safe_dump({"d": doc}, default_flow_style=flow, allow_unicode=True)
    assert _same(config._fast_load(text), _pyyaml(text))


@pytest.mark.parametrize("text", ["a: !!seq abc\n", "a: !!str [1, 2]\n", "!!str {b: 1}\n", "a: !!map [1]\n",
                                  "a: !!int [1]\n", "a: !!float {x: 1}\n"])
def test_an_explicit_tag_on_the_wrong_kind_of_node_is_refused_as_pyyaml_refuses_it(tmp_path, text):
    with pytest.raises((yaml.YAMLError, TypeError)) as theirs:
        _pyyaml(text)
    with pytest.raises(theirs.type):
        config._fast_load(text)
    path = tmp_path / "tagged.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match="invalid YAML"):
        config.read_yaml(path)


@pytest.mark.parametrize("text", ["a: !!seq\n", "a: !!map\n", "a: !!str\n", "a: !!float 1\n", "a: !!int '7'\n"])
def test_explicit_tags_on_empty_and_quoted_values_match_pyyaml(text):
    try:
        want = _pyyaml(text)
    except yaml.YAMLError as exc:
        with pytest.raises(type(exc)):
            config._fast_load(text)
        return
    assert _same(config._fast_load(text), want)


@pytest.mark.parametrize("text, says", [
    ("pursuit: {rate_hz: 1.0e+308}\n", "pursuit.rate_hz: must be <= 1000"),
    ("pursuit: {rate_hz: 1.0e-308}\n", "pursuit.rate_hz: must be >= 0.1"),
    (f"safety: {{stop_repeats: {10**400}}}\n", "safety.stop_repeats: must be <= 100"),
    ("safety: {mcs_max_age_s: 1.0e+308}\n", "safety.mcs_max_age_s: must be <= 60"),
    ("pursuit: {lmax_m: 1.0e+300}\n", "pursuit.lmax_m: must be <= 1e+09"),
])
def test_drive_config_numbers_have_sane_bounds(tmp_path, text, says):
    """Values that would hang the loop (a 1e308 Hz rate) or switch a watchdog off (a 1e308 s age)."""
    from av4ev_cli.drive.drive_config import load_drive_config

    path = tmp_path / "drive.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=says.replace("+", r"\+")):
        load_drive_config(path)


@pytest.mark.parametrize("origin, says", [
    ("{lat: .nan, lon: -86.9}", "origin.lat: must be finite numbers"),
    ("{lat: 40.4, lon: .nan}", "origin.lon: must be finite numbers"),
    (f"{{lat: 40.4, lon: -86.9, alt: {10**400}}}", "origin.alt: must be a number of degrees or metres"),
    ("{lat: 40.4, lon: -86.9, alt: 1.0e+300}", "origin.alt: must be a finite number of metres"),
])
def test_origin_errors_name_the_field(tmp_path, origin, says):
    from av4ev_cli.track import load_track

    text = (REPO / "tracks" / "purdue-gp.yaml").read_text()
    start = text.index("origin: {")
    text = text[:start] + f"origin: {origin}" + text[text.index("\n", start):]
    path = tmp_path / "t.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=says):
        load_track(path)


def test_a_tab_says_what_to_do(tmp_path):
    path = tmp_path / "tab.yaml"
    path.write_text("name: x\n\tclosed: true\n")
    with pytest.raises(InputError, match="line 2: .*tab.*YAML indents with spaces only") as e:
        config.read_yaml(path)
    assert "\n" not in str(e.value)
