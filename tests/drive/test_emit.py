"""The emit stage: what each tick writes to the log (channels, payloads, decimation, --log-raw) and the
live view's status dict (its keys, every 10th tick)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from av4ev_cli.drive.control import Proposal
from av4ev_cli.drive.drive_config import SafetyConfig
from av4ev_cli.drive.emit import LogEmit, NoLog, StatusEmit, Tick
from av4ev_cli.drive.geofence import TrackFrame
from av4ev_cli.drive.localise import PoseEstimate
from av4ev_cli.drive.perceive import Perceive, Perceived
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.drive.run_score import RunScore, Score
from av4ev_cli.drive.safety import Safety, Verdict
from av4ev_cli.drive.samples import CameraFrame, GnssFix, ImuSample, McsFeedback
from av4ev_cli.drive.watchdog import Command
from av4ev_cli.sim.kinematic_kart import KartState
from av4ev_cli.track import Track

IMG = np.zeros((2, 2, 3), np.uint8)
STATUS_KEYS = {"t_s", "lap", "laps", "lap_times_s", "sectors_s", "speed_mps", "steer_deg", "cmd_speed_mps", "ages_s",
               "latency_ms", "stopped", "causes", "xte_m", "off_track", "delta_best_s", "delta_plan_s"}


class FakeLog:
    """Records every RunLog call as (method, first args)."""

    def __init__(self, fail: bool = False) -> None:
        self.calls: list[tuple] = []
        self.fail = fail

    def record(self, topic, t_s, payload):
        if self.fail:
            raise OSError("disk full")
        self.calls.append(("record", topic, t_s, payload))

    def __getattr__(self, name):
        return lambda *args, **kw: self.calls.append((name, *args))

    def topics(self) -> list[str]:
        return [c[1] if c[0] == "record" else c[0] for c in self.calls]


class Pipeline:
    cal = type("Cal", (), {"reference_offset_m": (1.2, 0.0)})()


def tick(k: int, *, samples=(), truth=None, perceived=None, event=None, target=None, initialised=True) -> Tick:
    pose = PoseEstimate(k * 0.02, 1.0, 2.0, 0.3, 4.0, initialised, True)
    verdict = Verdict(Command(5.0, 3.0), event == "stop", ["gnss-stale"] if event == "stop" else [], event)
    return Tick(k, k * 0.02, list(samples), pose, truth, truth or pose, perceived, Proposal(Command(5.0, 3.0), target),
                verdict, 0.004, Score(0.25, False))


def emitter(raw: bool = False, geo=None, log=None) -> tuple[LogEmit, FakeLog]:
    log = log or FakeLog()
    safety = Safety(SafetyConfig(), ("gnss", "mcs"), 5.0)
    return LogEmit(log, geo, raw, 20_000, safety, Perceive(Pipeline())), log


def test_every_tick_the_pose_and_command_every_fifth_the_timing_truth_and_lookahead():
    emit, log = emitter()
    emit(tick(1))
    assert log.topics() == ["pose", "/drive/command", "maybe_flush"]
    assert log.calls[1][3] == {"steer_deg": 5.0, "speed_mps": 3.0, "stopped": False}
    log.calls.clear()
    emit(tick(5, truth=KartState(7.0, 8.0, 0.5), target=(3.0, 4.0), initialised=False))
    assert log.topics() == ["/drive/command", "/drive/timing", "/sim/truth", "lookahead", "maybe_flush"]
    timing, truth = log.calls[1][3], log.calls[2][3]
    assert timing == {"latency_ms": 4.0, "period_ms": 20.0, "ages_s": {"gnss": math.inf, "mcs": math.inf}}
    assert truth == {"x_m": 7.0, "y_m": 8.0, "yaw_rad": 0.5, "speed_mps": 0.0, "xte_m": 0.25}
    assert emit.wants_xte(5, True) and not emit.wants_xte(6, True) and not emit.wants_xte(5, False)


def test_the_inputs_and_with_log_raw_every_one():
    fix = GnssFix(0.1, 10.0, 20.0, 0.02, "rtk-fixed")
    samples = [ImuSample(0.1, 0.2, 0.01), fix, GnssFix(0.2, math.nan, math.nan, 0.02, "gps"),
               McsFeedback(0.1, 2.0, -3.0), CameraFrame(0.05, IMG)]
    emit, log = emitter(geo=lambda x, y: (40.0 + y * 1e-5, -86.0 + x * 1e-5, 180.0))
    emit.inputs(samples, 0.12)
    assert log.topics() == ["gnss", "/mcs/feedback"]  # a NaN fix has no latitude
    assert log.calls[0] == ("gnss", 0.1, pytest.approx(40.0002), pytest.approx(-85.9999), 180.0, 0.02)
    raw, log = emitter(raw=True)
    raw.inputs(samples, 0.12)
    assert log.topics() == ["/raw/imu", "/raw/gnss", "/raw/gnss", "/mcs/feedback", "raw_image"]
    assert log.calls[0][3] == {"yaw_rad": 0.2, "yaw_rate_radps": 0.01}
    assert log.calls[1][3] == {"x_m": 10.0, "y_m": 20.0, "sigma_m": 0.02, "quality": "rtk-fixed"}
    assert log.calls[4][:3] == ("raw_image", 0.05, IMG)


def test_the_scan_and_image_and_the_safety_events():
    emit, log = emitter()
    scan = type("Scan", (), {"angles_rad": np.zeros(3), "ranges_m": np.ones(3)})()
    emit(tick(2, perceived=Perceived(CameraFrame(0.03, IMG), scan), event="stop"))
    assert log.topics()[:3] == ["scan", "image", "/drive/watchdog"]
    assert log.calls[0][1] == 0.03 and log.calls[0][4] == (1.2, 0.0)
    assert log.calls[2][3] == {"event": "stop", "causes": ["gnss-stale"]}
    log.calls.clear()
    emit.safety_event(3.0, Verdict(Command(0.0, 1.0), False, [], "resume"))
    assert log.calls == [("record", "/drive/watchdog", 3.0, {"event": "resume"})]


def test_the_exit_record_never_masks_the_reason_the_loop_ends():
    emit, log = emitter()
    emit.exit(9.5, 5, -4.0)
    assert log.calls == [("record", "/drive/watchdog", 9.5, {"event": "exit", "stops_sent": 5, "steer_deg": -4.0})]
    broken, _ = emitter(log=FakeLog(fail=True))
    broken.exit(9.5, 5, -4.0)  # no exception
    assert not NoLog().wants_xte(0, True)


def test_the_status_dict_every_tenth_tick():
    a = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    xy = np.column_stack([10 * np.cos(a), 10 * np.sin(a)])
    frame = TrackFrame(Track("ring", xy, np.full(100, 2.0), np.full(100, 2.0), True))
    score = RunScore(frame, RaceLine.from_xyv(np.column_stack([xy, np.full(100, 2.0)]), True))
    got: list[dict] = []
    view = StatusEmit(got.append, 3, score, Safety(SafetyConfig(), ("camera",), 5.0))
    for k in range(21):
        view(tick(k))
    assert [s["t_s"] for s in got] == [0.0, 0.2, 0.4] and set(got[0]) == STATUS_KEYS
    s = got[1]
    assert (s["lap"], s["laps"], s["speed_mps"], s["steer_deg"], s["cmd_speed_mps"], s["xte_m"]) == (
        1, 3, 4.0, 5.0, 3.0, 0.25)
    assert s["ages_s"] == {"camera": math.inf} and s["latency_ms"] == 4.0 and s["off_track"] == 0
    assert view.wants_xte(10) and not view.wants_xte(11)
    assert not StatusEmit(None, 3, score, Safety(SafetyConfig(), (), 5.0)).wants_xte(10)


def test_the_static_scene_goes_out_at_the_start_and_at_every_second_of_loop_time():
    """Issue 22 item 2: a viewer that seeks, or connects late, gets the track again within a second."""
    from conftest import REPO

    from av4ev_cli.track import load_track

    track = load_track(REPO / "tracks" / "purdue-gp.yaml")
    line = RaceLine(track.xy_m, np.full(len(track.xy_m), 3.0), closed=True)
    emit, log = emitter()
    emit.scene(track, line)
    for k in range(1, 160):  # 50 Hz: 0.02 .. 3.18 s
        emit(tick(k))
    scenes = [c for c in log.calls if c[0] == "scene_static"]
    assert [t_s for _, t_s, _ in scenes] == pytest.approx([0.0, 1.0, 2.0, 3.0])
    assert all(lines is scenes[0][2] for _, _, lines in scenes) and set(scenes[0][2]) == {"left", "right", "raceline"}
    emit, log = emitter()
    emit(tick(50))  # no scene given (a replay's first tick before it): nothing to repeat
    assert "scene_static" not in log.topics()


def test_the_static_scene_on_a_real_log_is_one_entity_a_second(cli, tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from av4ev_cli.errors import ExitStatus

    log = tmp_path / "r.mcap"
    assert cli("drive", "--mode", "reactive", "--duration", "3.5", "--log", log).code == ExitStatus.OK
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        scenes = [(m.log_time, u.entities[0]) for _, _, m, u in reader.iter_decoded_messages(topics=["/scene"])]
    t0_ns = scenes[0][0]
    times_s = [round((t - t0_ns) / 1e9, 3) for t, _ in scenes]
    assert times_s == [0.0, 1.033, 2.033, 3.033], times_s  # 30 Hz ticks: the first at or after each second
    assert {e.id for _, e in scenes} == {"track"} and all(len(e.lines) == 3 for _, e in scenes)
    assert all(e.timestamp.ToNanoseconds() == t for t, e in scenes)
