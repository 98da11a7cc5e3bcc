"""The drive session builder on its own (no terminal, no typer): the simulator, a replay of a --log-raw log,
and the kart against the emulator (armed at once, as --arm), each built, run and closed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import REPO, kart_config
from mcap.reader import make_reader

from av4ev_cli.drive.replay import ReplayBackend
from av4ev_cli.errors import InputError
from av4ev_cli.resources import SearchPath
from av4ev_cli.session.drive_files import open_drive_files
from av4ev_cli.session.drive_request import DriveRequest, Headless, KartRequest
from av4ev_cli.session.drive_session import DriveSession, build_drive_session
from av4ev_cli.sim.sim_backend import SimBackend


def search(kind):
    return SearchPath.default(kind, REPO, Path("/nonexistent-av4ev-config"))


def build(request: DriveRequest, log: Path, operator: Headless | None = None) -> DriveSession:
    operator = operator or Headless()
    files = open_drive_files(request, search, operator)
    return build_drive_session(request, files, log, operator)


def read(path: Path) -> tuple[dict[str, dict], list[str], dict[str, list[dict]]]:
    """(metadata by name, attachment names, JSON messages by topic) of a closed log."""
    with open(path, "rb") as f:
        r = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
        att = [a.name for a in r.iter_attachments()]
        msgs: dict[str, list[dict]] = {}
        for _, ch, m in r.iter_messages(topics=["/drive/command", "/drive/watchdog", "/mcs/feedback"]):
            msgs.setdefault(ch.topic, []).append(json.loads(m.data))
    return meta, att, msgs


def test_a_simulated_session(tmp_path):
    request = DriveRequest("pursuit", duration_s=3.0, seed=2, max_speed_mps=4.0)
    with build(request, tmp_path / "sim.mcap") as session:
        assert isinstance(session.backend, SimBackend) and session.arm is None and session.corrections is None
        assert session.setup.max_speed_mps == 4.0 and session.raceline_source == "optimised"
        result = session.run()
    s = session.summary(result)
    assert (s["backend"], s["ended"], s["seed"], s["raceline_source"]) == ("sim", "duration", 2, "optimised")
    assert s["log_path"] == str(tmp_path / "sim.mcap") and "preflight" not in s and "ntrip" not in s
    meta, att, msgs = read(tmp_path / "sim.mcap")  # closed: readable to its summary
    av = meta["av4ev"]
    assert (av["mode"], av["backend"], av["seed"], av["max_speed_mps"], av["duration_s"]) == (
        "pursuit", "sim", "2", "4.0", "3.0")
    assert json.loads(av["config_json"])["camera"]["rate_hz"] == 30.0 and "replay_of" not in av
    assert {"track/purdue-gp.yaml", "vehicle/av4ev-gokart.yaml", "calibration/oakd-bev.yaml"} <= set(att)
    assert len(msgs["/drive/command"]) == 151 and msgs["/drive/watchdog"][-1]["event"] == "exit"


def test_the_files_are_checked_first_and_name_the_bad_one(tmp_path):
    with pytest.raises(InputError, match="nowhere"):
        open_drive_files(DriveRequest("pursuit", track="nowhere"), search, Headless())
    with pytest.raises(InputError) as e:
        open_drive_files(DriveRequest("pursuit", sim_faults=("gnss-dropout@x",)), search, Headless())
    assert e.value.where == "sim_fault"  # the caller names it (drive: --sim-fault)
    files = open_drive_files(DriveRequest("pursuit", config=REPO / "configs" / "drive.yaml"), search, Headless())
    assert files.cap_mps == 5.0 and REPO / "configs" / "drive.yaml" in files.inputs(
        DriveRequest("pursuit", config=REPO / "configs" / "drive.yaml"))


def test_a_replayed_session_recomputes_the_commands(tmp_path):
    raw, again = tmp_path / "raw.mcap", tmp_path / "again.mcap"
    with build(DriveRequest("reactive", duration_s=1.0, seed=5, log_raw=True), raw) as session:
        session.run()
    replay = DriveRequest("reactive", backend="replay", replay_input=raw)
    operator = Headless()
    with build(replay, again, operator) as session:
        assert isinstance(session.backend, ReplayBackend) and session.setup.perception is not None
        result = session.run()
    assert result.summary["ended"] == "end-of-log" and operator.warnings == []
    a, b = read(raw)[2]["/drive/command"], read(again)[2]["/drive/command"]
    assert len(a) == len(b) > 20 and a == b
    assert read(again)[0]["av4ev"]["replay_of"] == str(raw)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw.read_bytes()[: raw.stat().st_size * 2 // 3])
    open_drive_files(DriveRequest("reactive", backend="replay", replay_input=cut), search, operator)
    assert len(operator.warnings) == 1 and "cut short" in operator.warnings[0]


class Armed(Headless):
    """The headless operator, recording what the preflight said."""

    def __init__(self) -> None:
        super().__init__()
        self.preflight: list = []

    def preflight_done(self, result) -> None:
        self.preflight.append(result)


def test_a_kart_session_against_the_emulator(tmp_path, kart):
    emu = kart(**kart_config(pose=True, imu_heading_offset_deg=222.0, slcan_pty=False, seed=3))
    devices = KartRequest(emu.mcs_port, gnss_port=emu.gnss_port, imu_port=emu.imu_port, auto_rearm=True,
                          kill_switch_tested=True, preflight_duration_s=1.0)
    request = DriveRequest("pursuit", backend="kart", kart=devices, duration_s=3.0)
    operator = Armed()
    with build(request, tmp_path / "kart.mcap", operator) as session:
        assert session.backend.name == "kart" and session.preflight["ok"] and session.arm is not None
        assert operator.preflight and operator.preflight[0].ok
        assert emu.command.speed_mps == 0.0  # only neutral until armed
        session.arm()
        result = session.run()
    s = session.summary(result)
    assert s["backend"] == "kart" and s["preflight"] == {"ok": True, "failed": [], "skipped_failures": False}
    assert emu.stats.commands > 60 and emu.command.speed_mps == 0.0  # it drove, and the last command is a stop
    meta, _, msgs = read(tmp_path / "kart.mcap")
    av = meta["av4ev"]
    assert json.loads(av["preflight_json"])["kill_switch_answer"] == "flag"
    assert (av["skip_preflight"], av["preflight_failed"], av["kill_switch_tested"], av["ntrip"]) == (
        "false", "", "true", "")
    assert len(msgs["/mcs/feedback"]) > 20 and max(c["speed_mps"] for c in msgs["/drive/command"]) > 0.5


def test_a_headless_session_keeps_no_log_and_drives_the_same(tmp_path):
    """log_path None (a campaign's run): no file, the same figures as the logged run; a config given as data."""
    from av4ev_cli.drive.drive_config import DriveConfig

    request = DriveRequest("pursuit", duration_s=3.0, seed=2, sim_faults=("gnss-dropout@1:1",))
    with build(request, tmp_path / "logged.mcap") as session:
        logged = session.summary(session.run())
    operator = Headless()
    files = open_drive_files(request, search, operator, DriveConfig().with_overrides({"pursuit.kp": 2.0}))
    with build_drive_session(request, files, None, operator) as session:
        assert session.log is None
        result = session.run()
    headless = session.summary(result)
    assert headless["log_path"] is None and list(tmp_path.iterdir()) == [tmp_path / "logged.mcap"]
    for key in ("ended", "lap_times_s", "off_track_events", "stops", "rms_cross_track_error_m",
                "max_cross_track_error_m", "sim_time_s"):
        assert headless[key] == logged[key], key
    assert 0 < result.least_margin_m < 5
    kart = DriveRequest("pursuit", backend="kart", kart=KartRequest(mcs_port="/dev/null"))
    with pytest.raises(ValueError, match="keeps its log"):
        build_drive_session(kart, files, None, operator)
