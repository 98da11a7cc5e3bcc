"""``drive --backend kart`` runs the preflight checks before it arms, and ``--ntrip`` feeds the receiver:
against the software kart (MCS, GNSS receiver and BNO055 on ptys) and a local NTRIP caster."""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gnss"))
from _caster import Caster  # noqa: E402

from av4ev_cli.errors import ExitStatus

REPO = Path(__file__).resolve().parents[2]
PW = "s3cret-Pw"


@pytest.fixture
def pose_kart(kart):
    from av4ev_cli.emulate.emulator import pose_sensors
    from av4ev_cli.plant import PlantParams
    from av4ev_cli.track import load_track
    from av4ev_cli.vehicle import load_vehicle

    veh = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    track = load_track(REPO / "tracks" / "purdue-gp.yaml")

    def start(**extra):
        kw = {**pose_sensors(track, veh, gnss=True, imu=True, imu_heading_offset_deg=222.0), **extra}
        return kart(params=PlantParams.from_vehicle(veh), slcan_pty=False, seed=3, **kw)

    return start


class MaxSpeed:
    """The fastest command the emulated MCS heard while this watched (a thread polling at 200 Hz)."""

    def __init__(self, emu) -> None:
        self.emu, self.max_mps = emu, 0.0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.max_mps = max(self.max_mps, self.emu.command.speed_mps)
            time.sleep(0.005)

    def stop(self) -> float:
        self._stop.set()
        self._t.join(1)
        return self.max_mps


def _drive(cli, emu, tmp_path: Path, *extra: str):
    return cli("drive", "--mode", "pursuit", "--backend", "kart", "--mcs-port", emu.mcs_port, "--gnss-port",
               emu.gnss_port, "--imu-port", emu.imu_port, "--arm", "--preflight-duration", "1",
               "--log", tmp_path / "run.mcap", "--json", *extra)


def _metadata(path: Path) -> dict[str, str]:
    with open(path, "rb") as f:
        return next(dict(m.metadata) for m in make_reader(f).iter_metadata() if m.name == "av4ev")


def test_a_failed_check_refuses_to_arm_and_nothing_moves(cli, tmp_path, pose_kart):
    emu = pose_kart()
    watch = MaxSpeed(emu)
    r = _drive(cli, emu, tmp_path, "--duration", "2")  # no --kill-switch-tested, not a terminal: not confirmed
    fastest = watch.stop()
    assert r.code == ExitStatus.FAILED, r.err
    assert "preflight failed (kill switch)" in r.err and "--skip-preflight" in r.err and "Traceback" not in r.err
    assert "NO GO" in r.err and "test the remote kill switch today" in r.err  # the table and its hint
    assert fastest == 0.0 and emu.command.speed_mps == 0.0  # only neutral went to the MCS
    assert not (tmp_path / "run.mcap").exists()  # nothing ran, so there is no run log


def test_the_receiver_without_rtk_fails_with_the_corrections_hint(cli, tmp_path, pose_kart):
    emu = pose_kart(gnss_fix="float")
    r = _drive(cli, emu, tmp_path, "--duration", "2", "--kill-switch-tested")
    assert r.code == ExitStatus.FAILED
    assert "preflight failed (GNSS fix)" in r.err and "check that the corrections arrive" in r.err
    assert emu.command.speed_mps == 0.0


def test_a_receiver_waiting_for_corrections_fails_without_ntrip(cli, tmp_path, pose_kart):
    emu = pose_kart(gnss_fix="rtcm")  # no corrections: a plain GPS fix
    r = _drive(cli, emu, tmp_path, "--duration", "2", "--kill-switch-tested")
    assert r.code == ExitStatus.FAILED and "preflight failed (GNSS fix)" in r.err and "gps" in r.err
    assert emu.command.speed_mps == 0.0


def test_skip_preflight_drives_and_the_log_records_the_override(cli, tmp_path, pose_kart):
    emu = pose_kart()
    watch = MaxSpeed(emu)
    r = _drive(cli, emu, tmp_path, "--duration", "2", "--skip-preflight")
    fastest = watch.stop()
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["preflight"] == {"ok": False, "failed": ["kill switch"], "skipped_failures": True}
    assert "--skip-preflight: driving anyway" in r.err
    assert fastest > 0.5  # it drove
    meta = _metadata(tmp_path / "run.mcap")
    assert meta["skip_preflight"] == "true" and meta["preflight_failed"] == "kill switch"
    assert meta["kill_switch_tested"] == "false"
    verdict = json.loads(meta["preflight_json"])
    assert verdict["ok"] is False and verdict["kill_switch_answer"] == "no"
    assert {c["name"]: c["status"] for c in verdict["checks"]}["GNSS fix"] == "PASS"


def test_a_passed_preflight_is_in_the_log(cli, tmp_path, pose_kart):
    emu = pose_kart()
    r = _drive(cli, emu, tmp_path, "--duration", "1.5", "--kill-switch-tested")
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["preflight"] == {"ok": True, "failed": [], "skipped_failures": False}
    meta = _metadata(tmp_path / "run.mcap")
    assert meta["skip_preflight"] == "false" and meta["preflight_failed"] == "" and meta["kill_switch_tested"] == "true"
    checks = {c["name"]: c for c in json.loads(meta["preflight_json"])["checks"]}
    assert checks["kill switch"]["value"] == "tested today (operator)"
    assert checks["MCS neutral echo"]["status"] == "PASS" and checks["NTRIP corrections"]["status"] == "SKIP"


def test_ntrip_corrections_flow_through_preflight_and_the_drive(cli, tmp_path, pose_kart, shared_data, monkeypatch):
    capture = shared_data / "rtcm" / "pygpsdata-MIXED-RTCM3BADCRC.log"
    caster = Caster(capture.read_bytes(), password=PW, hold_s=None)
    monkeypatch.setenv("AV4EV_NTRIP_PASSWORD", PW)
    emu = pose_kart(gnss_fix="rtcm")  # RTK fixed only while corrections reach it
    try:
        r = _drive(cli, emu, tmp_path, "--duration", "1.5", "--kill-switch-tested", "--ntrip",
                   f"ntrip://kart@127.0.0.1:{caster.port}/VRS1", "--gga-interval", "0.5")
    finally:
        caster.stop()
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["ntrip"]["frames"] == 6 and s["ntrip"]["bad_crc_frames"] == 1
    assert s["ntrip"]["source"] == f"ntrip://kart@127.0.0.1:{caster.port}/VRS1 (NTRIP 2)"
    assert caster.gga and caster.gga[0].startswith("$GPGGA")  # the receiver's own position went to the VRS caster
    meta = _metadata(tmp_path / "run.mcap")
    assert meta["ntrip"] == s["ntrip"]["source"]
    checks = {c["name"]: c for c in json.loads(meta["preflight_json"])["checks"]}
    assert checks["NTRIP corrections"]["status"] == "PASS" and "6 frames" in checks["NTRIP corrections"]["value"]
    assert checks["RTCM to receiver"]["status"] == "PASS", checks["RTCM to receiver"]
    assert checks["GNSS fix"]["status"] == "PASS" and checks["GNSS fix"]["value"].startswith("rtk-fixed")
    heard = emu.rtcm_stats()  # the receiver got exactly the good frames, once each
    assert heard.framing.good_frames == 6 and heard.framing.bad_crc_frames == 0 and heard.framing.dropped_bytes == 0
    assert sorted(heard.framing.by_type) == ["1077", "1087", "1097", "1127", "1230", "4072"]
    assert PW not in r.out + r.err and PW.encode() not in (tmp_path / "run.mcap").read_bytes()


def test_preflight_options_only_with_the_kart(cli):
    r = cli("drive", "--mode", "pursuit", "--skip-preflight")
    assert r.code == ExitStatus.USAGE and "only with --backend kart" in r.err
    r = cli("drive", "--mode", "pursuit", "--ntrip", "ntrip://u@h:2101/M")
    assert r.code == ExitStatus.USAGE and "only with --backend kart" in r.err


def test_live_view_shows_the_corrections(shared_data):
    """The drive's terminal view has the NTRIP rows (rate, frames, types, ages) and the caster's drops."""
    import io

    from av4ev_cli.cli.drive_cmd import LiveView
    from av4ev_cli.cli.env import Environment
    from av4ev_cli.gnss import ntrip
    from av4ev_cli.gnss.corrections import Corrections, CorrectionsConfig

    caster = Caster((shared_data / "rtcm" / "pygpsdata-NTRIP-1300-1302.log").read_bytes(), password=PW, hold_s=0.2)
    corr = Corrections(CorrectionsConfig(ntrip.parse_url(f"ntrip://kart@127.0.0.1:{caster.port}/BASE2"), PW))
    corr.client.backoff_s = (0.2,)
    corr.attach_receiver_port(io.BytesIO())
    err = io.StringIO()
    st = {"t_s": 1.0, "lap": 1, "laps": 3, "lap_times_s": [], "sectors_s": [], "speed_mps": 0.0, "cmd_speed_mps": 0.0,
          "steer_deg": 0.0, "ages_s": {"gnss": 0.05}, "latency_ms": 0.3, "xte_m": 0.0, "off_track": 0,
          "stopped": False, "causes": []}
    try:
        with corr:
            assert corr.wait_first_frame(3.0)
            end = time.monotonic() + 5.0  # the stream ends after its data: the client reconnects
            while corr.report()["connected_times"] < 2 and time.monotonic() < end:
                time.sleep(0.05)
            with LiveView(Environment(stderr=err, stderr_isatty=True), "pursuit", "kart", True, corrections=corr) as v:
                for ev in corr.events():  # the drive's status hook hands the caster's drops to the view
                    v.ntrip_note = ev.message
                v.update(st)
                v._live.refresh()
    finally:
        caster.stop()
    text = err.getvalue()
    assert "corrections" in text and "frames" in text and "RTCM types" in text and "1057×" in text
    assert "lost" in v.ntrip_note or "back after" in v.ntrip_note  # the caster's drop reached the view
    assert "│ NTRIP " in text and ("attempt" in text or "reconnecting" in text)


def test_the_casters_drops_are_said_and_logged(cli, tmp_path, pose_kart, shared_data, monkeypatch):
    capture = shared_data / "rtcm" / "pygpsdata-MIXED-RTCM3BADCRC.log"
    caster = Caster(capture.read_bytes(), password=PW, hold_s=0.3)  # each stream ends after 0.3 s
    monkeypatch.setenv("AV4EV_NTRIP_PASSWORD", PW)
    emu = pose_kart(gnss_fix="rtcm")
    try:
        r = _drive(cli, emu, tmp_path, "--duration", "1.5", "--kill-switch-tested", "--ntrip",
                   f"ntrip://kart@127.0.0.1:{caster.port}/VRS1")
    finally:
        caster.stop()
    assert r.code == ExitStatus.OK, r.err
    warned = [ln for ln in r.err.splitlines() if ln.startswith("warning: NTRIP")]
    assert any("lost" in ln for ln in warned), r.err  # not a terminal: said on stderr
    with open(tmp_path / "run.mcap", "rb") as f:
        events = [json.loads(m.data) for _, c, m in make_reader(f).iter_messages(topics=["/ntrip/event"])]
    assert {e["kind"] for e in events} >= {"disconnected"} and all(PW not in e["message"] for e in events)
    assert r.json()["ntrip"]["connected_times"] >= 2


def test_ntrip_on_reactive_says_it_needs_pursuit(cli):
    r = cli("drive", "--mode", "reactive", "--backend", "kart", "--mcs-port", "/dev/null", "--camera", "0", "--arm",
            "--ntrip", "ntrip://u@127.0.0.1:2101/M")
    assert r.code == ExitStatus.USAGE and "--ntrip/--rtcm-port: only with --mode pursuit" in r.err


def test_a_lost_mcs_link_ends_the_run_with_one_line(cli, tmp_path, pose_kart):
    """The emulated kart's ptys vanish mid-drive (its process died, the USB cable came out): the drive
    does not carry on to --duration as if nothing happened."""
    emu = pose_kart()

    def cut_when_driving() -> None:
        end = time.monotonic() + 30.0
        while emu.command.speed_mps <= 0.0 and time.monotonic() < end:
            time.sleep(0.01)
        time.sleep(1.0)
        emu.close()

    t = threading.Thread(target=cut_when_driving, daemon=True)
    t.start()
    r = _drive(cli, emu, tmp_path, "--duration", "10", "--kill-switch-tested")
    t.join(1)
    assert r.code == ExitStatus.FAILED, r.err
    last = [ln for ln in r.err.splitlines() if ln.strip()][-1]
    assert last.startswith("error: ") and ("MCS link is lost" in last or "no info report from the MCS" in last)
    assert "kill switch" in last and "Traceback" not in r.err
    with open(tmp_path / "run.mcap", "rb") as f:  # the log is closed properly, with the exit stops
        events = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/drive/watchdog"])]
    assert any(e.get("event") == "exit" for e in events)
