"""``av4ev record-waypoints`` end to end: real captures, the simulator, errors, recovery, signals, live view."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import sigint_default

from av4ev_cli.errors import ExitStatus
from av4ev_cli.geo import Origin
from av4ev_cli.gnss.nmea import parse_bytes
from av4ev_cli.gnss.receiver_model import loop_stream
from av4ev_cli.gnss.recorder import Journal, Recorder, RecorderSettings, read_journal
from av4ev_cli.track import Track, load_track
from av4ev_cli.track_io import save_track

CAPTURES = ["ublox-zed-f9p_hpg1.11.log", "telit-he910.log", "skytraq-dgps.log", "bundg_zeus_9.log", "haicom-305N.log"]
KEYS = {"n_points", "length_m", "closed", "accepted_fixes", "rejected", "source", "duration_s", "output"}
REASONS = {"no_fix", "below_min_fix", "bad_value", "out_of_order", "jump"}


def circle_track(path: Path, radius_m: float = 12.0) -> Path:
    a = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    xy = np.column_stack([radius_m * np.cos(a), radius_m * np.sin(a)])
    save_track(Track("circle", xy, np.full(60, 2.0), np.full(60, 2.0), True,
                     origin=Origin(40.4377, -86.9444, 180.0)), path)
    return path


# --- real captures ----------------------------------------------------------------------
def test_zed_f9p_stands_still(cli, shared_data, tmp_path):
    out = tmp_path / "zed.yaml"
    r = cli("record-waypoints", "--nmea-file", shared_data / "nmea" / CAPTURES[0], "--min-fix", "gps", "-o", out,
            "--json")
    assert r.code == ExitStatus.FAILED
    s = r.json()
    assert s["accepted_fixes"] == 655 and s["output"] is None and s["n_points"] == 0
    assert "did not move" in r.err and "no track" in r.err
    assert not out.exists() and not (tmp_path / "zed.yaml.journal").exists()
    assert len((tmp_path / "zed.fixes.csv").read_text().splitlines()) == 656
    assert s["stream"]["skipped_bytes"] > 1_000_000 and s["duration_s"] == pytest.approx(654.0)


def test_zed_f9p_default_min_fix_rejects_plain_gps(cli, shared_data, tmp_path):
    r = cli("record-waypoints", "--nmea-file", shared_data / "nmea" / CAPTURES[0], "-o", tmp_path / "z.yaml", "--json")
    s = r.json()
    assert r.code == ExitStatus.FAILED and s["accepted_fixes"] == 0 and s["rejected"]["below_min_fix"] == 655
    assert s["min_fix"] == "rtk-float"


def test_telit_empty_sentences_skipped(cli, shared_data, tmp_path):
    r = cli("record-waypoints", "--nmea-file", shared_data / "nmea" / "telit-he910.log", "--min-fix", "gps",
            "-o", tmp_path / "t.yaml", "--json")
    s = r.json()
    assert s["rejected"]["no_fix"] == 37 and s["accepted_fixes"] == 186
    lats = [float(row.split(",")[2]) for row in (tmp_path / "t.fixes.csv").read_text().splitlines()[1:]]
    assert min(lats) > 50.8  # no empty field became latitude 0


@pytest.mark.parametrize("name", CAPTURES)
@pytest.mark.parametrize("level", ["gps", "dgps"])
def test_all_captures_run(cli, shared_data, tmp_path, name, level):
    r = cli("record-waypoints", "--nmea-file", shared_data / "nmea" / name, "--min-fix", level,
            "-o", tmp_path / "c.yaml", "--json")
    assert r.code in (ExitStatus.OK, ExitStatus.FAILED), r.err
    s = r.json()
    assert set(s) >= KEYS and set(s["rejected"]) == REASONS
    assert (r.code == ExitStatus.OK) == (s["output"] is not None) == (tmp_path / "c.yaml").exists()
    if r.code == ExitStatus.OK:
        t = load_track(tmp_path / "c.yaml")
        assert t.n_points == s["n_points"] and t.origin is not None
    assert not (tmp_path / "c.yaml.journal").exists()


def test_moving_capture_makes_a_track(cli, shared_data, tmp_path):
    r = cli("record-waypoints", "--nmea-file", shared_data / "nmea" / "bundg_zeus_9.log", "--min-fix", "gps",
            "-o", tmp_path / "boat.yaml", "--json", "--spacing", "2")
    s = r.json()
    assert r.code == ExitStatus.OK and s["n_points"] > 100 and s["length_m"] > 300 and not s["closed"]
    seg = load_track(tmp_path / "boat.yaml").segment_lengths_m[:-1]
    assert np.allclose(seg, 2.0, atol=0.1)


# --- simulator and options ---------------------------------------------------------------
def test_sim_closed_loop(cli, tmp_path):
    trk = circle_track(tmp_path / "circle.yaml")
    r = cli("record-waypoints", "--sim", trk, "--auto-close", "--min-length", "30", "-o", tmp_path / "o.yaml",
            "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["closed"] and s["ended"] == "loop closed" and s["source"] == f"sim {trk}"
    t = load_track(tmp_path / "o.yaml")
    assert t.closed and t.length_m == pytest.approx(2 * math.pi * 12.0, rel=0.02)
    assert t.segment_lengths_m.max() < 1.0 and t.segment_lengths_m[-1] > 0.2  # no overlapping ends
    assert np.allclose(t.w_left_m, 1.8) and t.origin is not None


def test_sim_shipped_purdue(cli, tmp_path):
    r = cli("record-waypoints", "--sim", "--auto-close", "--min-fix", "rtk-fixed", "--half-width", "2.5",
            "--projection", "equirectangular", "-o", tmp_path / "p.yaml", "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["closed"] and 400 < s["length_m"] < 470 and s["rejected"]["below_min_fix"] == 30  # 3 s of float
    t = load_track(tmp_path / "p.yaml")
    assert t.projection == "equirectangular" and np.allclose(t.w_right_m, 2.5)


def test_origin_option_and_period(cli, tmp_path):
    trk = circle_track(tmp_path / "circle.yaml")
    r = cli("record-waypoints", "--sim-track", trk, "--origin", "40.4377,-86.9444,180", "--period", "0.5",
            "-o", tmp_path / "o.yaml", "--json")
    s = r.json()
    assert r.code == ExitStatus.OK and s["origin"] == {"lat": 40.4377, "lon": -86.9444, "alt": 180.0}
    t = load_track(tmp_path / "o.yaml")
    r_m = np.hypot(*t.xy_m.T)
    assert np.all(np.abs(r_m - 12.0) < 0.5)  # the simulated circle in the track's own frame


@pytest.mark.parametrize("args,needle", [
    ([], "exactly one source"),
    (["--sim", "--nmea-file", "x"], "exactly one source"),
    (["--sim", "--min-fix", "rtk"], "--min-fix"),
    (["--sim", "--spacing", "1", "--period", "1"], "not both"),
    (["--sim", "--spacing", "-1"], "--spacing"),
    (["--sim", "--what", "middle"], "--what"),
    (["--sim", "--origin", "91,0"], "--origin"),
    (["--sim", "--projection", "utm"], "--projection"),
    (["--nmea-file", "missing.nmea"], "file not found"),
    (["--sim-track", "no-such-track"], "no track"),
    (["--topic", "/x", "--sim"], "--topic goes with --bag"),
    (["--sim", "--vehicle", "no-such-kart"], "no vehicle"),
    (["--sim", "--max-duration", "nan"], "--max-duration"),
    (["--sim", "--half-width", "nan"], "--half-width"),
    (["--port", "/dev/null", "--baud", "0"], "--baud"),
    (["--port", "/dev/null"], "cannot open the serial port"),
    (["--bag", "/bin/ls"], "not a readable MCAP file"),
])
def test_bad_usage_exit_2(cli, tmp_path, args, needle):
    r = cli("record-waypoints", *args, "-o", tmp_path / "o.yaml")
    assert r.code == ExitStatus.USAGE and needle in r.err and len(r.err.strip().splitlines()) == 1
    assert not (tmp_path / "o.yaml.journal").exists()


def test_output_folder_missing(cli, tmp_path):
    r = cli("record-waypoints", "--sim", "-o", tmp_path / "nope" / "o.yaml")
    assert r.code == ExitStatus.USAGE and "does not exist" in r.err


def test_leftover_journal_refuses_to_overwrite(cli, tmp_path):
    (tmp_path / "o.yaml.journal").write_text("{}\n")
    r = cli("record-waypoints", "--sim", "-o", tmp_path / "o.yaml")
    assert r.code == ExitStatus.USAGE and "--recover" in r.err
    assert (tmp_path / "o.yaml.journal").read_text() == "{}\n"


def test_max_speed_option(cli, tmp_path):
    data = loop_stream(laps=1.3, radius_m=15.0, speed_mps=3.0, rate_hz=1.0)
    f = tmp_path / "fast.nmea"
    f.write_bytes(data)
    r = cli("record-waypoints", "--nmea-file", f, "--max-speed", "1.0", "-o", tmp_path / "o.yaml", "--json")
    assert r.json()["rejected"]["jump"] > 0  # 3 m/s is impossible for a 1 m/s vehicle (3 m per fix, 2 m allowed)


# --- recovery -------------------------------------------------------------------------------
def test_recover_from_journal(cli, tmp_path):
    out = tmp_path / "r.yaml"
    settings = RecorderSettings(auto_close=True, min_length_m=40.0)
    j = Journal(tmp_path / "r.yaml.journal", {"output": str(out), "source": "test", "settings": settings.to_dict()})
    rec = Recorder(settings, j)
    for f in parse_bytes(loop_stream(laps=1.3, radius_m=15.0))[0]:
        rec.offer(f)
    j.sync(force=True)  # as after kill -9: no close, journal left behind
    r = cli("record-waypoints", "--recover", j.path, "-o", out, "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["closed"] and s["accepted_fixes"] == rec.stats.accepted and s["journal_removed"]
    assert not j.path.exists() and load_track(out).closed
    rec.finish()
    assert s["n_points"] == len(rec.points)


def test_recover_to_other_file_keeps_journal(cli, tmp_path):
    j = Journal(tmp_path / "a.yaml.journal", {"settings": RecorderSettings().to_dict()})
    rec = Recorder(RecorderSettings(), j)
    for f in parse_bytes(loop_stream(laps=0.5))[0]:
        rec.offer(f)
    j.close(remove=False)
    r = cli("record-waypoints", "--recover", j.path, "-o", tmp_path / "b.yaml", "--spacing", "1", "--json")
    s = r.json()
    assert r.code == ExitStatus.OK and not s["journal_removed"] and j.path.exists()
    assert np.allclose(load_track(tmp_path / "b.yaml").segment_lengths_m[:-1], 1.0, atol=0.01)


def _bad_checksums() -> bytes:
    good = loop_stream(laps=0.2)
    return b"".join(ln[:-2] + (b"00" if ln[-2:] != b"00" else b"11") + b"\r\n"
                    for ln in good.split(b"\r\n") if ln)


@pytest.mark.parametrize("content,needle", [
    (b"", "no valid NMEA was found: the input was empty"),
    (b"\x7fELF\x02\x01" + bytes(range(256)) * 40, "no valid NMEA was found in 10246 bytes: "),
    (_bad_checksums(), "no valid NMEA was found in "),
])
def test_nmea_file_without_nmea_fails_cleanly(cli, tmp_path, content, needle):
    f = tmp_path / "x.nmea"
    f.write_bytes(content)
    r = cli("record-waypoints", "--nmea-file", f, "-o", tmp_path / "o.yaml", "--json")
    s = r.json()
    assert r.code == ExitStatus.USAGE and s["accepted_fixes"] == 0 and s["stream"]["epochs"] == 0
    last = r.err.strip().splitlines()[-1]
    assert last.startswith("error: no track written: " + needle) and "passed the gates" not in last
    st = s["stream"]
    if content:
        assert f"{st['bad_checksum']} with a bad checksum" in last and f"{st['skipped_bytes']} bytes skipped" in last
    if content.startswith(b"$"):
        assert st["bad_checksum"] == st["sentences"] > 100 and st["bytes"] == len(content)
    assert not (tmp_path / "o.yaml.journal").exists() and not (tmp_path / "o.yaml").exists()


@pytest.mark.parametrize("settings,field", [
    ('{"spacing_m": "x"}', "spacing_m: must be a number"), ('{"spacing_m": -3}', "spacing_m: must be > 0, got -3"),
    ('{"spacing_m": 0.5, "period_s": 2}', "give exactly one of spacing_m and period_s"),
    ('{"origin": [1]}', "origin: "), ('{"what": "middle"}', "what: "),
    ('{"min_speed_mps": -1}', "min_speed_mps: must be >= 0, got -1")])
def test_recover_bad_settings_header(cli, tmp_path, settings, field):
    p = tmp_path / "s.journal"
    p.write_text(f'{{"av4ev_journal": 1, "settings": {settings}}}\n')
    r = cli("record-waypoints", "--recover", p, "-o", tmp_path / "o.yaml")
    assert r.code == ExitStatus.USAGE and "journal header has invalid settings: " + field in r.err, r.err
    assert len(r.err.strip().splitlines()) == 1


def _journal_with(tmp_path: Path, garbage_at: int | None, torn: bool) -> Path:
    j = Journal(tmp_path / "g.yaml.journal", {"settings": RecorderSettings().to_dict()})
    for f in parse_bytes(loop_stream(laps=0.5))[0]:
        j.append(f)
    j.close(remove=False)
    lines = j.path.read_bytes().split(b"\n")
    if garbage_at is not None:
        lines[garbage_at] = b"\x00\x00 garbage {"
    data = b"\n".join(lines)
    if torn:
        data += b'{"t": 12.0, "lat": 4'
    j.path.write_bytes(data)
    return j.path


def test_recover_torn_last_line_is_normal(cli, tmp_path):
    r = cli("record-waypoints", "--recover", _journal_with(tmp_path, None, torn=True), "-o", tmp_path / "g.yaml",
            "--json")
    assert r.code == ExitStatus.OK and "cut short" in r.err and "damaged" not in r.err
    assert r.json()["journal_last_line_torn"] and r.json()["journal_lines_bad"] == 1


def test_recover_garbage_in_the_middle_is_damage(cli, tmp_path):
    r = cli("record-waypoints", "--recover", _journal_with(tmp_path, 20, torn=False), "-o", tmp_path / "g.yaml",
            "--json")
    assert r.code == ExitStatus.OK and "1 unreadable line(s) before the end of the journal" in r.err
    assert "kill -9" not in r.err and "cut short" not in r.err
    assert not r.json()["journal_last_line_torn"] and r.json()["journal_lines_bad"] == 1


def test_spacing_longer_than_the_drive(cli, tmp_path):
    # the simulated lap of purdue-gp is 451 m: at 1000 m spacing it makes one point, but it did move
    r = cli("record-waypoints", "--sim", "--spacing", "1000", "-o", tmp_path / "o.yaml", "--json")
    assert r.code == ExitStatus.FAILED
    reason = r.json()["no_track_reason"]
    assert "did not move" not in reason and "1000 m apart" in reason and "smaller spacing" in reason
    assert 440 < float(reason.split("the path is ")[1].split(" m")[0]) < 480


def test_gpsd_errors_name_the_option_the_user_typed(cli, tmp_path):
    r = cli("record-waypoints", "--gpsd", "127.0.0.1:1", "-o", tmp_path / "g.yaml")
    assert r.code == ExitStatus.USAGE and "--gpsd" in r.err and "--gpsd-server" not in r.err and "127.0.0.1:1" in r.err
    r = cli("record-waypoints", "--gpsd", "127.0.0.1:99999", "-o", tmp_path / "g.yaml")
    assert r.code == ExitStatus.USAGE and r.err.startswith("error: --gpsd: ") and "--gpsd-server" not in r.err


def test_recover_garbage(cli, tmp_path):
    p = tmp_path / "g.journal"
    p.write_bytes(os.urandom(300))
    r = cli("record-waypoints", "--recover", p, "-o", tmp_path / "o.yaml")
    assert r.code == ExitStatus.USAGE and "not an av4ev" in r.err


# --- subprocesses: kill -9, SIGTERM, Ctrl-C, live view ----------------------------------------------
def _start(tmp_path: Path, *extra: str) -> subprocess.Popen:
    """A real `av4ev` process replaying, at receiver speed, a 10 Hz RTK stream that moves from its first fix."""
    stream = tmp_path / "drive.nmea"
    stream.write_bytes(loop_stream(rate_hz=10.0, laps=1.0))
    env = {**os.environ, "AV4EV_CONFIG_DIR": str(tmp_path / "cfg")}
    return subprocess.Popen([sys.executable, "-m", "av4ev_cli", "record-waypoints", "--nmea-file", str(stream),
                             "--realtime", "--spacing", "0.1", "-o", str(tmp_path / "k.yaml"), *extra], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=sigint_default)


def _wait_lines(path: Path, n: int, timeout_s: float = 20.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if path.exists() and path.read_bytes().count(b"\n") >= n:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} never reached {n} lines")


def test_kill_9_loses_at_most_one_second_and_recovers(cli, tmp_path):
    proc = _start(tmp_path)
    journal = tmp_path / "k.yaml.journal"
    try:
        _wait_lines(journal, 6)  # header + 0.5 s of 10 Hz fixes at 3 m/s: points are being made
        time.sleep(0.7)  # keep recording, so the kill lands in steady state
        t_kill = time.time()
        proc.kill()
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    lines = journal.read_text().splitlines()
    last_rx = json.loads(lines[-1])["rx"]
    assert last_rx >= t_kill - 1.0  # every fix accepted up to one second before the kill is on disk
    assert not (tmp_path / "k.yaml").exists()
    r = cli("record-waypoints", "--recover", journal, "-o", tmp_path / "k.yaml", "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["accepted_fixes"] == len(lines) - 1 and s["n_points"] >= 3 and not journal.exists()
    assert load_track(tmp_path / "k.yaml").n_points == s["n_points"]


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_writes_track(tmp_path, sig, code):
    proc = _start(tmp_path, "--json")
    journal = tmp_path / "k.yaml.journal"
    try:
        _wait_lines(journal, 6)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    s = json.loads(out)
    assert s["output"] == str(tmp_path / "k.yaml") and s["n_points"] >= 3 and s["ended"].startswith(
        "terminated" if code == ExitStatus.SIGTERM else "interrupted")
    assert load_track(tmp_path / "k.yaml").n_points == s["n_points"]
    rows = (tmp_path / "k.fixes.csv").read_text().splitlines()
    assert s["accepted_fixes"] >= 5 and len(rows) == s["accepted_fixes"] + 1  # every fix so far, none lost
    assert not journal.exists()


def test_live_view_on_a_terminal(tmp_path):
    master, slave = os.openpty()
    trk = circle_track(tmp_path / "circle.yaml")
    env = {**os.environ, "AV4EV_CONFIG_DIR": str(tmp_path / "cfg"), "COLUMNS": "100", "TERM": "xterm"}
    proc = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "record-waypoints", "--sim-track", str(trk),
                             "--auto-close", "--min-length", "30", "-o", str(tmp_path / "l.yaml")], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            b = os.read(master, 65536)
        except OSError:
            break
        if not b:
            break
        chunks.append(b)
    proc.wait(30)
    os.close(master)
    text = b"".join(chunks).decode("utf-8", "replace")
    assert proc.returncode == ExitStatus.OK
    for label in ("fix", "satellites", "accuracy", "points", "distance", "speed", "rejected"):
        assert label in text
    assert "rtk-fixed" in text and "\x1b[" in text  # drawn with terminal control codes


# --- outputs: never an input, never replaced by accident, written together (issue 8) ----------------
def _stray(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp") or p.name.startswith(".av4ev"))


def _capture(tmp_path: Path, shared_data: Path) -> Path:
    cap = tmp_path / "cap.log"
    cap.write_bytes((shared_data / "nmea" / "bundg_zeus_9.log").read_bytes())
    return cap


@pytest.mark.parametrize("args,out", [
    (["--nmea-file", "cap.log", "--min-fix", "gps"], "cap.log"),
    (["--nmea-file", "cap.log", "--min-fix", "gps"], "link.yaml"),  # a link to the input counts too
    (["--nmea-file", "cap.fixes.csv", "--min-fix", "gps"], "cap.yaml"),  # the derived CSV would replace it
    (["--nmea-file", "o.yaml.journal", "--min-fix", "gps"], "o.yaml"),  # so would the journal
])
def test_output_that_is_an_input_is_refused(cli, tmp_path, shared_data, args, out):
    cap = _capture(tmp_path, shared_data)
    (tmp_path / "link.yaml").symlink_to(cap)
    for name in ("cap.fixes.csv", "o.yaml.journal"):
        (tmp_path / name).write_bytes(cap.read_bytes())
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    r = cli("record-waypoints", *args[:1], tmp_path / args[1], *args[2:], "-o", tmp_path / out)
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1, r.err
    assert "input" in r.err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before
    assert _stray(tmp_path) == []


def test_recover_onto_its_own_journal_is_refused(cli, tmp_path):
    j = Journal(tmp_path / "J.journal", {"settings": RecorderSettings().to_dict()})
    rec = Recorder(RecorderSettings(), j)
    for f in parse_bytes(loop_stream(laps=0.5))[0]:
        rec.offer(f)
    j.close(remove=False)
    before = j.path.read_bytes()
    r = cli("record-waypoints", "--recover", j.path, "-o", j.path)
    assert r.code == ExitStatus.USAGE and "same file as the input" in r.err
    assert j.path.read_bytes() == before and not (tmp_path / "J.fixes.csv").exists()


def test_existing_output_needs_force(cli, tmp_path):
    trk = circle_track(tmp_path / "circle.yaml")
    out, csv = tmp_path / "o.yaml", tmp_path / "o.fixes.csv"
    assert cli("record-waypoints", "--sim", trk, "-o", out).code == ExitStatus.OK
    pair = out.read_bytes(), csv.read_bytes()
    r = cli("record-waypoints", "--sim", trk, "--spacing", "1", "-o", out)
    assert r.code == ExitStatus.USAGE and "exists" in r.err and "--force" in r.err and str(out) in r.err
    assert (out.read_bytes(), csv.read_bytes()) == pair
    csv.unlink()  # the CSV alone is an output too
    csv.write_text("mine\n")
    r = cli("record-waypoints", "--sim", trk, "-o", tmp_path / "o.yaml", "--force")
    assert r.code == ExitStatus.OK, r.err
    r = cli("record-waypoints", "--sim", trk, "--spacing", "1", "-o", out, "--force")
    assert r.code == ExitStatus.OK and np.median(load_track(out).segment_lengths_m) == pytest.approx(1.0, abs=0.02)
    csv2 = tmp_path / "p.fixes.csv"
    csv2.write_text("mine\n")
    r = cli("record-waypoints", "--sim", trk, "-o", tmp_path / "p.yaml")
    assert r.code == ExitStatus.USAGE and str(csv2) in r.err and csv2.read_text() == "mine\n"


def test_failed_run_leaves_the_earlier_pair(cli, tmp_path, shared_data):
    trk = circle_track(tmp_path / "circle.yaml")
    out, csv = tmp_path / "o.yaml", tmp_path / "o.fixes.csv"
    assert cli("record-waypoints", "--sim", trk, "-o", out).code == ExitStatus.OK
    pair = out.read_bytes(), csv.read_bytes()
    # the ZED-F9P capture stands still: no track; its fixes must not replace the earlier track's CSV
    r = cli("record-waypoints", "--nmea-file", shared_data / "nmea" / CAPTURES[0], "--min-fix", "gps", "--force",
            "-o", out, "--json")
    assert r.code == ExitStatus.FAILED and "left as they were" in r.err
    assert (out.read_bytes(), csv.read_bytes()) == pair
    s = r.json()
    assert s["output"] is None and s["fixes_csv"] is None
    kept = read_journal(tmp_path / "o.yaml.journal")  # the 655 fixes are kept in the journal
    assert len(kept.fixes) == 655 and _stray(tmp_path) == []


def test_nmea_file_that_cannot_be_read(cli, tmp_path):
    out = tmp_path / "o.yaml"
    r = cli("record-waypoints", "--nmea-file", "/proc/self/mem", "-o", out)
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1 and "Input/output error" in r.err, r.err
    assert not (tmp_path / "o.yaml.journal").exists() and list(tmp_path.iterdir()) == []
    r = cli("record-waypoints", "--sim", circle_track(tmp_path / "circle.yaml"), "-o", out)  # nothing blocks it
    assert r.code == ExitStatus.OK, r.err


def _limited(limit_bytes: int):
    """preexec_fn: files larger than ``limit_bytes`` cannot be written (EFBIG), as on a full disk."""
    import resource

    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return apply


def test_journal_write_failure_stops_cleanly(tmp_path):
    # purdue-gp: a 210 kB journal; it cannot grow past 100 kB, the track and CSV of the fixes so far can be written
    env = {**os.environ, "AV4EV_CONFIG_DIR": str(tmp_path / "cfg")}
    p = subprocess.run([sys.executable, "-m", "av4ev_cli", "record-waypoints", "--sim", "-o", "o.yaml", "--json"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60,
                       preexec_fn=_limited(100_000))
    assert p.returncode == ExitStatus.FAILED, p.stderr
    assert "Traceback" not in p.stderr and p.stderr.strip().splitlines()[-1].startswith("error: stopped: cannot "
                                                                                         "write the journal")
    s = json.loads(p.stdout)
    assert s["ended"].startswith("stopped: cannot write the journal") and "File too large" in s["ended"]
    assert s["output"] == "o.yaml" and 300 < s["accepted_fixes"] < 1100
    assert load_track(tmp_path / "o.yaml").n_points == s["n_points"]
    assert len((tmp_path / "o.fixes.csv").read_text().splitlines()) == s["accepted_fixes"] + 1
    assert not (tmp_path / "o.yaml.journal").exists() and _stray(tmp_path) == []


def test_full_disk_keeps_a_recoverable_journal(cli, tmp_path):
    # a real 64 kB tmpfs (needs root to mount): the journal fills it, then the track cannot be written either
    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)],
                                           capture_output=True).returncode != ExitStatus.OK:
        pytest.skip("cannot mount a tmpfs here")
    try:
        r = cli("record-waypoints", "--sim", "-o", disk / "o.yaml", "--json")
        assert r.code == ExitStatus.FAILED and "Traceback" not in r.err
        assert r.err.strip().splitlines()[-1].startswith("error: stopped: cannot write the journal")
        s = r.json()
        assert "No space left on device" in s["ended"] and s["output"] is None
        assert "kept in" in s["no_track_reason"] and _stray(disk) == []
        assert sorted(p.name for p in disk.iterdir()) == ["o.yaml.journal"]
        r2 = cli("record-waypoints", "--recover", disk / "o.yaml.journal", "-o", tmp_path / "back.yaml", "--json")
        assert r2.code == ExitStatus.OK, r2.err
        assert 100 < r2.json()["accepted_fixes"] <= s["accepted_fixes"] and r2.json()["journal_lines_bad"] <= 1
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_output_that_is_a_device_is_refused(cli, tmp_path):
    r = cli("record-waypoints", "--sim", "-o", "/dev/full")
    assert r.code == ExitStatus.USAGE and "not a regular file" in r.err and len(r.err.strip().splitlines()) == 1
    assert Path("/dev/full").is_char_device()


def test_source_failing_before_any_fix_leaves_no_journal(cli, tmp_path, monkeypatch):
    from av4ev_cli.errors import InputError
    from av4ev_cli.gnss import sources

    def failing(*args, **kwargs):
        def gen():
            yield None
            raise InputError("the receiver sent something impossible", "port")
        return sources.Source("serial test", gen())

    monkeypatch.setattr(sources, "serial_port", failing)
    r = cli("record-waypoints", "--port", "/dev/ttyFAKE", "-o", tmp_path / "o.yaml")
    assert r.code == ExitStatus.USAGE and r.err.startswith("error: --port: the receiver sent something impossible")
    assert list(tmp_path.iterdir()) == []  # no journal to block the next run
