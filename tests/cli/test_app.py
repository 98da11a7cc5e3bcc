"""The av4ev entry point: version, help, usage errors, optional-value options, lazy commands, --debug."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from av4ev_cli.cli import app as app_mod
from av4ev_cli.cli.app import COMMANDS, expand_optional_values
from av4ev_cli.errors import ExitStatus

REPO = Path(__file__).resolve().parents[2]
HEAVY = ("numpy", "scipy", "matplotlib", "cv2", "osqp", "can", "cantools", "mcap", "foxglove", "pymap3d", "pyproj",
         "serial")


def _python(code: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                          env=dict(os.environ, PYTHONPATH=str(REPO), **env), timeout=60)


def test_version_and_help(cli, capsys):
    r = cli("--version")
    assert r.code == ExitStatus.OK and r.out.startswith("av4ev ")
    capsys.readouterr()
    r = cli("--help")  # typer prints help on the process's stdout
    out = capsys.readouterr().out
    assert r.code == ExitStatus.OK and "track" in out and "optimize-raceline" in out and "record-waypoints" in out
    assert "--install-completion" in out and "--debug" in out
    for cmd in (["track", "show"], ["track", "import"], ["track", "list"], ["optimize-raceline"], ["record-waypoints"]):
        r = cli(*cmd, "--help")
        assert r.code == ExitStatus.OK and "Example" in capsys.readouterr().out, cmd


@pytest.mark.parametrize("args", [[], ["track"]])
def test_no_subcommand_prints_the_help_alone(cli, capsys, args):
    r = cli(*args)
    out = capsys.readouterr().out
    assert r.code == ExitStatus.OK and "Usage: av4ev" in out and "Commands" in out
    assert "error" not in r.err and not r.err.strip(), r.err


def test_help_shows_no_bool_placeholder_and_optional_values(cli, capsys):
    seen = ""
    for cmd in ([], ["track", "show"], ["track", "import"], ["optimize-raceline"], ["record-waypoints"]):
        assert cli(*cmd, "--help").code == ExitStatus.OK
        out = capsys.readouterr().out
        assert "<bool>" not in out, cmd
        seen += out
    rows = [ln.split() for ln in seen.splitlines() if ln.startswith("│")]
    assert ["│", "--gpsd", "[HOST:PORT]"] in [r[:3] for r in rows]
    assert ["│", "--sim", "[TRACK]"] in [r[:3] for r in rows]


def test_usage_errors_are_one_line_exit_2(cli):
    for args in (["nonsense"], ["track", "show", "--bogus"], ["track", "show"], ["optimize-raceline", "purdue-gp",
                                                                                  "--step", "abc"]):
        r = cli(*args)
        assert r.code == ExitStatus.USAGE, args
        lines = [ln for ln in r.err.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in r.err, r.err


def test_a_missing_choice_lists_the_choices_on_one_line(cli):
    r = cli("drive", "--laps", "1")
    assert r.code == ExitStatus.USAGE
    assert r.err.strip() == ("error: Missing option '--mode'. Choose from: pursuit, reactive "
                             "(see 'av4ev drive --help')"), r.err


def test_optional_values_rewrite():
    f = expand_optional_values
    assert f(["record-waypoints", "--gpsd", "-o", "x.yaml"]) == ["record-waypoints", "--gpsd", "-o", "x.yaml"]
    assert f(["record-waypoints", "--gpsd", "10.0.0.2:2947", "-o", "x"]) == [
        "record-waypoints", "--gpsd-server", "10.0.0.2:2947", "-o", "x"]
    assert f(["record-waypoints", "--gpsd=host:1"]) == ["record-waypoints", "--gpsd-server", "host:1"]
    assert f(["record-waypoints", "-o", "x", "--sim", "monza"]) == ["record-waypoints", "-o", "x", "--sim-track", "monza"]
    assert f(["record-waypoints", "-o", "x", "--sim"]) == ["record-waypoints", "-o", "x", "--sim"]
    assert f(["track", "show", "--sim", "x"]) == ["track", "show", "--sim", "x"]  # other commands untouched


def test_errors_name_the_optional_value_flag_as_typed(cli, tmp_path):
    r = cli("record-waypoints", "--sim", "no-such-track", "-o", tmp_path / "x.yaml")
    assert r.code == ExitStatus.USAGE and "no-such-track" in r.err and "--sim-track" not in r.err
    r = cli("record-waypoints", "--sim", "--spacing", "-1", "-o", tmp_path / "x.yaml")
    assert r.code == ExitStatus.USAGE and "--spacing" in r.err
    r = cli("record-waypoints", "--gpsd", "127.0.0.1:1", "-o", tmp_path / "x.yaml")  # nothing listens on port 1
    assert r.code != ExitStatus.OK and "--gpsd" in r.err and "--gpsd-server" not in r.err, r.err


def _boom(exc: BaseException):
    def raise_it(*args, **kwargs):
        raise exc

    return raise_it


def test_unexpected_error_is_one_line_with_a_hint(cli, monkeypatch):
    import av4ev_cli.cli.track_cmd as track_cmd

    monkeypatch.delenv("AV4EV_DEBUG", raising=False)
    monkeypatch.setattr(track_cmd, "open_track", _boom(ZeroDivisionError("division by zero")))
    r = cli("track", "show", "purdue-gp")
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert r.code == ExitStatus.FAILED and len(lines) == 1 and "Traceback" not in r.err
    assert "ZeroDivisionError: division by zero" in lines[0] and "--debug" in lines[0]


def test_debug_prints_the_traceback(cli, monkeypatch):
    import av4ev_cli.cli.track_cmd as track_cmd

    monkeypatch.delenv("AV4EV_DEBUG", raising=False)
    monkeypatch.setattr(track_cmd, "open_track", _boom(ZeroDivisionError("division by zero")))
    r = cli("--debug", "track", "show", "purdue-gp")
    assert r.code == ExitStatus.FAILED and "Traceback (most recent call last)" in r.err and "ZeroDivisionError" in r.err
    r = cli("track", "show", "purdue-gp")  # --debug does not stick to the next run
    assert "Traceback" not in r.err
    monkeypatch.setenv("AV4EV_DEBUG", "1")
    r = cli("track", "show", "purdue-gp")
    assert r.code == ExitStatus.FAILED and "Traceback (most recent call last)" in r.err


def test_output_exists_gets_the_force_hint_once(cli, monkeypatch, tmp_path):
    import av4ev_cli.cli.track_cmd as track_cmd
    from av4ev_cli.files import OutputExists

    monkeypatch.setattr(track_cmd, "open_track", _boom(OutputExists(tmp_path / "x.yaml")))
    r = cli("track", "show", "purdue-gp")
    assert r.code == ExitStatus.USAGE and r.err.strip() == f"error: {tmp_path / 'x.yaml'}: exists; add --force to replace it"
    said = OutputExists(tmp_path / "x.yaml")
    said.args = (f"{tmp_path / 'x.yaml'}: exists; add --force to replace it",)
    monkeypatch.setattr(track_cmd, "open_track", _boom(said))
    r = cli("track", "show", "purdue-gp")
    assert r.code == ExitStatus.USAGE and r.err.count("--force") == 1


def test_one_wording_of_an_existing_output(cli, tmp_path):
    """options.output_exists words it for the commands (options.check_output), record-waypoints'
    own refusal and app.main's catch-all alike: ``WHERE: exists; add --force to replace it``, once."""
    import ast

    mine = tmp_path / "mine.yaml"
    mine.write_text("mine\n")
    said = {
        "options.check_output": cli("optimize-raceline", "purdue-gp", "-o", mine),
        "record-waypoints": cli("record-waypoints", "--sim", "purdue-gp", "-o", mine),
        "app.main": cli("drive", "--mode", "pursuit", "--log", mine),  # files.check_output's own OutputExists
    }
    wants = {"options.check_output": f"-o {mine}", "record-waypoints": str(mine), "app.main": f"--log {mine}"}  # the flag is named too
    for route, r in said.items():
        assert r.code == ExitStatus.USAGE and r.err.strip() == f"error: {wants[route]}: exists; add --force to replace it", route
    assert mine.read_text() == "mine\n"
    pkg = Path(app_mod.__file__).resolve().parents[1]
    for path in pkg.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and "--force to" in node.value:
                assert path.name == "options.py", f"{path}:{node.lineno} words the --force hint itself"


def test_short_help_table_matches_the_commands():
    for name, (_, _, short) in COMMANDS.items():
        cmd = app_mod._load(name)
        assert cmd.help.strip().splitlines()[0].strip() == short, name


def test_importing_the_app_loads_no_heavy_library():
    code = ("import json, sys; import av4ev_cli.cli.app; from av4ev_cli.cli.app import main; "
            "main(['--help']); main(['--version']); "
            f"print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r} or "
            "m.startswith('av4ev_cli.cli.') and m.endswith('_cmd'))))")
    r = _python(code)
    assert r.returncode == ExitStatus.OK, r.stderr
    loaded = json.loads(r.stdout.strip().splitlines()[-1])
    assert loaded == [], loaded


def test_shell_completion_answers(tmp_path):
    r = subprocess.run([sys.executable, "-m", "av4ev_cli"], capture_output=True, text=True, cwd=tmp_path, timeout=60,
                       env=dict(os.environ, PYTHONPATH=str(REPO), _AV4EV_COMPLETE="complete_bash",
                                COMP_WORDS="av4ev tr", COMP_CWORD="1"))
    assert r.returncode == ExitStatus.OK and r.stdout.split() == ["track"], (r.stdout, r.stderr)


def test_commands_import_only_what_they_use(tmp_path):
    """track show: no scipy, no OSQP; optimize-raceline: the solver's scipy parts, not interpolate/spatial."""
    code = ("import json, sys; from av4ev_cli.cli.app import main; rc = [main(['track', 'show', 'purdue-gp', '--json'])]; "
            "shown = sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'osqp', 'matplotlib')); "
            "rc.append(main(['optimize-raceline', 'purdue-gp', '--step', '3', '--json'])); "
            "opt = sorted(m for m in sys.modules if m.startswith(('scipy.interpolate', 'scipy.spatial', 'scipy.optimize', "
            "'scipy.ndimage', 'matplotlib', 'pyproj'))); "
            "print(json.dumps([rc, shown, opt, 'osqp' in sys.modules]))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(REPO), AV4EV_CONFIG_DIR=str(tmp_path / "cfg")))
    assert r.returncode == ExitStatus.OK, r.stderr
    rc, shown, opt, osqp_loaded = json.loads(r.stdout.strip().splitlines()[-1])
    assert rc == [0, 0] and shown == [] and opt == [] and osqp_loaded
