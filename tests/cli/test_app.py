"""The av4ev entry point: version, help, usage errors, optional-value options."""

from av4ev_cli.cli.app import expand_optional_values


def test_version_and_help(cli, capsys):
    r = cli("--version")
    assert r.code == 0 and r.out.startswith("av4ev ")
    capsys.readouterr()
    r = cli("--help")  # typer prints help on the process's stdout
    out = capsys.readouterr().out
    assert r.code == 0 and "track" in out and "optimize-raceline" in out and "record-waypoints" in out
    for cmd in (["track", "show"], ["track", "import"], ["track", "list"], ["optimize-raceline"], ["record-waypoints"]):
        r = cli(*cmd, "--help")
        assert r.code == 0 and "Example" in capsys.readouterr().out, cmd


def test_usage_errors_are_one_line_exit_2(cli):
    for args in (["nonsense"], ["track", "show", "--bogus"], ["track", "show"], ["optimize-raceline", "purdue-gp",
                                                                                  "--step", "abc"]):
        r = cli(*args)
        assert r.code == 2, args
        lines = [ln for ln in r.err.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in r.err, r.err


def test_optional_values_rewrite():
    f = expand_optional_values
    assert f(["record-waypoints", "--gpsd", "-o", "x.yaml"]) == ["record-waypoints", "--gpsd", "-o", "x.yaml"]
    assert f(["record-waypoints", "--gpsd", "10.0.0.2:2947", "-o", "x"]) == [
        "record-waypoints", "--gpsd-server", "10.0.0.2:2947", "-o", "x"]
    assert f(["record-waypoints", "--gpsd=host:1"]) == ["record-waypoints", "--gpsd-server", "host:1"]
    assert f(["record-waypoints", "-o", "x", "--sim", "monza"]) == ["record-waypoints", "-o", "x", "--sim-track", "monza"]
    assert f(["record-waypoints", "-o", "x", "--sim"]) == ["record-waypoints", "-o", "x", "--sim"]
    assert f(["track", "show", "--sim", "x"]) == ["track", "show", "--sim", "x"]  # other commands untouched
