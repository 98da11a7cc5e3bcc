"""Others' text reaches the terminal literally: ESC sequences and rich markup from a caster, a DBC, a CAN log or a
device are printed as text, never run by the terminal or read as markup by rich (issue 22, item 12)."""

from __future__ import annotations

import io

import can
import pytest

from av4ev_cli.cli.env import Environment, use_env
from av4ev_cli.cli.literal import cell, markup, shown
from av4ev_cli.errors import ExitStatus
from av4ev_cli.links.can_bus import open_writer
from av4ev_cli.links.dbc import SHIPPED_DBC

NASTY = "\x1b[31mred\x1b[0m [bold]B[/bold] \r\x07\x9b\u202eevil"
SHOWN = "\\x1b[31mred\\x1b[0m [bold]B[/bold] \\x0d\\x07\\x9b\\u202eevil"


def test_shown_markup_and_cell():
    assert shown(NASTY) == SHOWN
    assert shown("plain: 4.2 m/s, ±30 %, σ 0.02 m, 🅱") == "plain: 4.2 m/s, ±30 %, σ 0.02 m, 🅱"
    assert shown("two\nlines\tand a tab") == "two\\x0alines\\x09and a tab"
    assert markup("[bold]x[/bold]") == "\\[bold]x\\[/bold]"
    assert cell(NASTY).plain == SHOWN and cell("x", "red").style == "red"


def _printed(markup_text: str) -> str:
    out = io.StringIO()
    from rich.console import Console

    Console(file=out, highlight=False, soft_wrap=True, width=200).print(markup_text, markup=True)
    return out.getvalue()


def test_markup_survives_rich():
    assert _printed(f"[red]x[/red] {markup(NASTY)}").strip() == f"x {SHOWN}"


def test_error_lines_are_literal(cli, tmp_path):
    r = cli("can-monitor", "--replay", tmp_path / "run[bold]\x1b[2J.asc")
    assert r.code == ExitStatus.USAGE
    assert "run[bold]\\x1b[2J.asc: file not found" in r.err and "\x1b" not in r.err


def test_preflight_table_values_and_hints_are_literal():
    from av4ev_cli.cli.preflight_cmd import print_result
    from av4ev_cli.preflight.checks import Check
    from av4ev_cli.preflight.run import PreflightResult

    res = PreflightResult([Check("GNSS link", "FAIL", f"lost: {NASTY}", "[green]ok[/green]", f"the receiver said {NASTY}"),
                           Check("disk", "PASS", "12 GB free")], "pursuit", 1.0)
    err = io.StringIO()
    with use_env(Environment(stdout=io.StringIO(), stderr=err, stderr_isatty=False)):
        from av4ev_cli.cli.env import get_env

        print_result(get_env(), res)
    text = err.getvalue()
    assert "\x1b" not in text and "\x07" not in text and "\r" not in text
    assert f"FAIL GNSS link: the receiver said {SHOWN}" in text
    assert "[green]ok[/green]" in text and "NO GO: 1 check(s) failed" in text


@pytest.fixture
def nasty_dbc(tmp_path):
    """The shipped DBC with ESC and markup in a unit: 0x101's speed is in ``\\x1b[31m[bold]m/s``."""
    p = tmp_path / "nasty.dbc"
    p.write_text(SHIPPED_DBC.read_text().replace('"m/s"', '"\x1b[31m[bold]m/s"'), encoding="cp1252")
    return p


def test_can_monitor_prints_decoded_signal_text_literally(cli, tmp_path, nasty_dbc, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # rich's width off a terminal: the whole table on one line per row
    log = tmp_path / "run.log"
    w = open_writer(log)
    for i in range(20):
        w.on_message_received(can.Message(timestamp=i * 0.2, arbitration_id=0x101, is_extended_id=False,
                                          data=bytes([42, 0, 0, 0])))
    w.stop()
    r = cli("can-monitor", "--replay", log, "--dbc", nasty_dbc)
    assert r.code == ExitStatus.OK, r.err
    assert "Speed 4.2 \\x1b[31m[bold]m/s" in r.err and "\x1b" not in r.err
    j = cli("can-monitor", "--replay", log, "--dbc", nasty_dbc, "--json").json()
    assert next(m for m in j["messages"] if m["id"] == 0x101)["last"] == {"Speed": 4.2}
