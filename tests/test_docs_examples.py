"""Every ``av4ev ...`` command line of the docs' code blocks runs as written, in an empty folder (issue 22,
item 19).

The lines are collected from docs/*.md (a ``\\`` at the end of a line continues it, a leading ``$ `` and a
trailing ``# comment`` are dropped, a ``| jq ...`` after the command is not run). Each runs in-process
(conftest.run_cli) in its own empty temporary folder, the current directory, and must exit 0, or what :data:`TABLE` says. The
table holds the lines that cannot run there as written, each with its reason: a device, a caster, a
synopsis (skipped); a file an earlier example makes (made first); a long run (shortened, where the
example allows). ``/tmp/`` in a line is the test's folder, ``../shared/data`` the data folder beside the
repository. A line that is neither runnable nor in the table fails the test, so does a table entry that
names no line.
"""

from __future__ import annotations

import re
import shlex
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import REPO, SHARED, kart_config, run_cli

from av4ev_cli.errors import ExitStatus

DOCS = REPO / "docs"
FENCE = re.compile(r"^\s*```")


@dataclass(frozen=True)
class Example:
    doc: str
    line: int
    text: str  # the command as written, continuation lines joined

    @property
    def argv(self) -> list[str]:
        """The words after ``av4ev``, without a trailing comment or a pipe into another program."""
        words = shlex.split(self.text, comments=True)[1:]
        return words[:words.index("|")] if "|" in words else words

    @property
    def key(self) -> str:
        return " ".join(self.argv)


def collect() -> list[Example]:
    out = []
    for doc in sorted(DOCS.glob("*.md")):
        lines = doc.read_text().splitlines()
        inside, i = False, 0
        while i < len(lines):
            if FENCE.match(lines[i]):
                inside, i = not inside, i + 1
                continue
            if inside:
                start, text = i, lines[i].strip()
                while text.endswith("\\") and i + 1 < len(lines):
                    i += 1
                    text = text[:-1].rstrip() + " " + lines[i].strip()
                text = text.removeprefix("$ ")
                if text.startswith("av4ev "):
                    out.append(Example(doc.name, start + 1, text))
            i += 1
    return out


# --- what some examples need first -------------------------------------------------------------------
def _run(args: list[str], cwd: Path) -> None:
    r = run_cli(args, cwd=cwd)
    assert r.code == ExitStatus.OK, (args, r.err)


def _calibration():
    from av4ev_cli.perception.calibration import load_calibration

    return load_calibration(REPO / "calibrations" / "oakd-bev.yaml")


def _png(path: Path, img) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(cv2.imencode(".png", img)[1].tobytes())


def frames(folder: str, masks: str | None = None, n: int = 2, size: tuple[int, int] = (640, 360)):
    """``n`` rendered camera frames in ``folder`` (and their grass masks in ``masks``)."""
    def make(cwd: Path) -> None:
        from av4ev_cli.perception.render import Scene, procedural_textures, render

        grass, asphalt = procedural_textures()
        for k in range(n):
            img, truth = render(_calibration(), size[0], size[1], grass, asphalt, Scene(seed=k), supersample=1)
            name = f"frame_{k:04d}.png" if n > 1 else Path(folder).name
            _png(cwd / (folder if n == 1 else f"{folder}/{name}"), img)
            if masks is not None:
                _png(cwd / masks / name, (truth > 0).astype("uint8") * 255)
    return make


def board(cwd: Path) -> None:
    from av4ev_cli.perception.render import Scene, procedural_textures, render

    grass, asphalt = procedural_textures()
    img, _ = render(_calibration(), 1280, 720, grass, asphalt, Scene(seed=5, board=(7, 5, 0.15, 2.6, 0.45, 0.0)),
                    supersample=2)
    _png(cwd / "board.png", img)


def my_calibration(cwd: Path) -> None:
    (cwd / "calibrations").mkdir(exist_ok=True)
    shutil.copy(REPO / "calibrations" / "oakd-bev.yaml", cwd / "calibrations" / "mykart.yaml")


def blf(cwd: Path) -> None:
    import can

    w = can.BLFWriter(str(cwd / "run.blf"))
    for i in range(100):
        w.on_message_received(can.Message(timestamp=1000.0 + 0.01 * i, arbitration_id=0x101, data=bytes(8),
                                          is_extended_id=False))
    w.stop()


def journal(cwd: Path) -> None:
    """The journal a killed ``record-waypoints`` leaves: a simulated lap's accepted fixes."""
    import time

    from av4ev_cli.gnss.nmea import parse_bytes
    from av4ev_cli.gnss.receiver_model import simulate
    from av4ev_cli.gnss.recorder import Journal, RecorderSettings
    from av4ev_cli.track import load_track

    (cwd / "tracks").mkdir()
    lap = b"".join(e for _, e in simulate(load_track(REPO / "tracks" / "purdue-gp.yaml")))
    j = Journal(cwd / "tracks" / "purdue.yaml.journal", {"output": "tracks/purdue.yaml", "source": "sim purdue-gp",
                                                         "settings": RecorderSettings().to_dict(),
                                                         "started_unix_s": time.time()})
    for fix in parse_bytes(lap)[0]:
        j.append(fix)
    j.close(remove=False)


def surveys(cwd: Path) -> None:
    if not SHARED.is_dir():
        pytest.skip("../shared/data not found")
    shutil.copy(SHARED / "purdue" / "boundary_left_rtk.csv", cwd / "outer.csv")
    shutil.copy(SHARED / "purdue" / "boundary_right_rtk.csv", cwd / "inner.csv")


def lap_runs(cwd: Path) -> None:
    """docs/laps.md's sources: a one-lap sim drive log as runs/run.mcap, old.mcap and new.mcap, and a simulated
    receiver's lap of purdue-gp as person.nmea."""
    from av4ev_cli.gnss.receiver_model import simulate
    from av4ev_cli.track import load_track

    (cwd / "runs").mkdir()
    _run(["drive", "--mode", "pursuit", "--laps", "1", "--max-speed", "5", "--log", "runs/run.mcap"], cwd)
    for name in ("old", "new"):
        shutil.copy(cwd / "runs" / "run.mcap", cwd / "runs" / f"{name}.mcap")
    lap = b"".join(e for _, e in simulate(load_track(REPO / "tracks" / "purdue-gp.yaml")))
    (cwd / "person.nmea").write_bytes(lap)


def old_recording(cwd: Path) -> None:
    """The original ROS 2 stack's recording of a Purdue lap (rosbag2, SQLite), as docs/ros2.md names it."""
    import sys

    if not SHARED.is_dir():
        pytest.skip("../shared/data not found")
    sys.path.insert(0, str(REPO / "tests" / "log"))
    import _ros2_bags

    _ros2_bags.original_bag(cwd / "rosbag2_2024_06_01-14_00_00", SHARED, "sqlite3", frames=3)


def old_recording_of_a_lap(cwd: Path) -> None:
    """docs/ros2.md's laps examples: a person's lap of purdue-gp (the receiver model's) as the original stack
    records it (/navsatfix in a rosbag2 folder, SQLite), and a one-lap sim drive log as run.mcap."""
    import sys

    from av4ev_cli.gnss.nmea import parse_bytes
    from av4ev_cli.gnss.receiver_model import simulate
    from av4ev_cli.track import load_track

    sys.path.insert(0, str(REPO / "tests" / "log"))
    import _ros2_bags

    epochs = b"".join(e for _, e in simulate(load_track(REPO / "tracks" / "purdue-gp.yaml")))
    fixes = [f for f in parse_bytes(epochs)[0] if f.lat_deg is not None and f.lon_deg is not None]
    t0_ns = 1_717_250_400_000_000_000  # 2024-06-01 14:00 UTC, the folder's name
    lap = _ros2_bags.Lap([t0_ns + round(k * 1e8) for k in range(len(fixes))], [f.lat_deg for f in fixes],
                         [f.lon_deg for f in fixes], [f.alt_m or 173.9 for f in fixes], [0.0] * len(fixes))
    store = _ros2_bags.typestore()
    _ros2_bags.write_bag(cwd / "rosbag2_2024_06_01-14_00_00", "sqlite3", {"/navsatfix/use": (
        "sensor_msgs/msg/NavSatFix", [(stamp + _ros2_bags.RECEIVE_DELAY_NS, _ros2_bags.navsatfix(store, lap, i))
                                      for i, stamp in enumerate(lap.stamps_ns)])})
    _run(["drive", "--mode", "pursuit", "--laps", "1", "--max-speed", "5", "--log", "run.mcap"], cwd)


def safety_spec(cwd: Path) -> None:
    """docs/campaign.md's safety.yaml, small: 2 seeds x 2 scenarios x 3 values of 3 s each."""
    (cwd / "safety.yaml").write_text("mode: pursuit\ntracks: [purdue-gp]\nseeds: 0..1\n"
                                     "faults: [none, gnss-dropout@1:1]\nlaps: 1\nduration_s: 3\n"
                                     "vary: {pursuit.kp: [1.5, 2.0, 2.5]}\n")


def gains_spec(cwd: Path) -> None:
    """docs/tune.md's gains.yaml, small: one lap of a 12 m ring (tracks/ring.yaml, about 13 s), 1 seed, 2 trials."""
    import math

    (cwd / "tracks").mkdir(exist_ok=True)
    points = [f"  - {{x: {12 * math.cos(2 * math.pi * k / 80):.4f}, y: {12 * math.sin(2 * math.pi * k / 80):.4f}, "
              "w_right: 2.5, w_left: 2.5}" for k in range(80)]
    (cwd / "tracks" / "ring.yaml").write_text(
        'name: "ring"\nclosed: true\nsource: "a test ring"\nlicense: "CC0-1.0"\n'
        "origin: {lat: 40.437687525, lon: -86.944410401, alt: 172.91}\nprojection: enu\ncenterline:\n"
        + "\n".join(points) + "\n")
    (cwd / "gains.yaml").write_text("mode: pursuit\ntracks: [ring]\nseeds: [0]\nlaps: 1\n"
                                    "params: {pursuit.kp: [1.5, 2.5], pursuit.lmin_m: [1.0, 3.0]}\ntrials: 2\n")


def run(*args: str) -> Callable[[Path], None]:
    return lambda cwd: _run(list(args), cwd)


def both(*steps: Callable[[Path], None]) -> Callable[[Path], None]:
    def make(cwd: Path) -> None:
        for step in steps:
            step(cwd)
    return make


def shorter(old: str, new: str) -> Callable[[list[str]], list[str]]:
    """Replace the words ``old`` by ``new`` (a shorter run where the example allows it)."""
    def edit(argv: list[str]) -> list[str]:
        text = " ".join(shlex.quote(a) for a in argv)
        assert old in text, (old, text)
        return shlex.split(text.replace(old, new))
    return edit


def free_ports(argv: list[str]) -> list[str]:
    """The example's fixed local ports (8765, 8766) swapped for free ones: another run on this machine may hold them."""
    import socket

    def free() -> str:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return str(s.getsockname()[1])

    return [free() if a in ("8765", "8766") else a for a in argv]


def plus(*words: str) -> Callable[[list[str]], list[str]]:
    return lambda argv: argv + list(words)


@dataclass(frozen=True)
class Spec:
    """How one example runs here: ``skip`` (the reason), ``setup`` (files made first), ``edit`` (a shorter
    run), ``emulator`` (the software kart's ptys linked at these names in the folder), ``exit``."""

    skip: str | None = None
    setup: Callable[[Path], None] | None = None
    edit: Callable[[list[str]], list[str]] | None = None
    emulator: tuple[str, ...] = ()
    exit: int = ExitStatus.OK


SYNOPSIS = Spec(skip="a synopsis (placeholders in capitals and [optional] parts), not a command")
DEVICE = "the kart's hardware ({}); the software kart runs the same commands in emulate.md and preflight.md"
CASTER = "an NTRIP caster on the network (tests/gnss/test_ntrip*.py run the client against casters)"
EMULATED = Spec(edit=plus("--duration", "1"))  # emulate runs until Ctrl-C: here for 1 s

TABLE: dict[tuple[str, str], Spec] = {
    ("campaign.md", "campaign safety.yaml --csv safety.csv --plot safety.png --fail-on off-track"):
        Spec(setup=safety_spec),
    ("campaign.md", "drive --mode pursuit --track purdue-gp --laps 3 --seed 12 --config safety-configs/vary-3.yaml "
                    "--sim-fault gnss-dropout@20:2"):
        Spec(setup=both(safety_spec, run("campaign", "safety.yaml")), edit=shorter("--laps 3", "--duration 3")),
    ("tune.md", "tune gains.yaml -o best.yaml"): Spec(setup=gains_spec),
    ("tune.md", "tune gains.yaml --multi --study gains-multi -o fast-and-safe.yaml --plot gains.png"):
        Spec(setup=gains_spec),
    ("tune.md", "drive --mode pursuit --track purdue-gp --config best.yaml"):
        Spec(setup=both(gains_spec, run("tune", "gains.yaml", "-o", "best.yaml")), edit=plus("--duration", "3")),
    ("laps.md", "laps runs/run.mcap --plot laps.png"): Spec(setup=lap_runs),
    ("laps.md", "laps runs/old.mcap runs/new.mcap --reference plan --csv laps.csv"): Spec(setup=lap_runs),
    ("laps.md", "laps person.nmea --track purdue-gp --reference runs/new.mcap:1"): Spec(setup=lap_runs),
    ("calibrate-bev.md", 'calibrate-bev [IMAGE] --image-points U,V U,V U,V U,V --ground-points X,Y X,Y X,Y X,Y'):
        SYNOPSIS,
    ("calibrate-bev.md", "calibrate-bev IMAGE --checkerboard COLSxROWS --square M --board-origin X,Y[,YAW] [...]"):
        SYNOPSIS,
    ("calibrate-bev.md", "calibrate-bev cones.png --image-points 58,702 712,493 1092,493 1666,702 --ground-points "
                         "3.048,2.6 12.192,2.6 12.192,-2.4 3.048,-2.4 -o calibrations/mykart.yaml --preview bev.png"):
        Spec(setup=frames("cones.png", n=1, size=(1920, 1080))),
    ("calibrate-bev.md", "calibrate-bev board.png --checkerboard 7x5 --square 0.15 --board-origin 2.6,0.45 "
                         "-o calibrations/mykart.yaml --preview bev.png"): Spec(setup=board),
    ("can.md", "can-monitor --interface socketcan --channel can0 --check"): Spec(skip=DEVICE.format("SocketCAN can0")),
    ("can.md", "can-monitor --interface slcan --channel /dev/ttyACM0 --sample-point 60 --log run.mcap"):
        Spec(skip=DEVICE.format("an SLCAN adapter")),
    ("can.md", "can-monitor --replay run.blf"): Spec(setup=blf),
    ("can.md", "can-monitor --replay run.blf --realtime"): Spec(setup=blf),
    ("can.md", "can-selftest --port /dev/ttyUSB0 --interface slcan --channel /dev/ttyACM0"):
        Spec(skip=DEVICE.format("the MCS and an SLCAN adapter")),
    ("drive.md", "drive --mode reactive"): Spec(edit=plus("--duration", "5")),  # 3 laps: 5 s of one here
    ("drive.md", "drive --mode pursuit --sim-fault gnss-dropout@20:2 --log fault.mcap --json"):
        Spec(edit=plus("--laps", "1")),  # the dropout at 20 s is in the first lap
    ("drive.md", "log info fault.mcap"):
        Spec(setup=run("drive", "--mode", "pursuit", "--sim-fault", "gnss-dropout@20:2", "--log", "fault.mcap",
                       "--laps", "1")),
    ("drive.md", "drive --mode reactive --backend kart --mcs-port /dev/ttyUSB0 --camera 0 --max-speed 2"):
        Spec(skip=DEVICE.format("the MCS and the camera")),
    ("drive.md", "drive --mode pursuit --backend kart --mcs-port /dev/ttyUSB0 --gnss-port /dev/ttyACM0 "
                 "--imu-port /dev/ttyUSB1 --max-speed 2"): Spec(skip=DEVICE.format("the MCS, receiver and IMU")),
    ("drive.md", "emulate --mcs-link /tmp/mcs --gnss-link /tmp/gnss --imu-link /tmp/imu"): EMULATED,
    ("drive.md", "drive --mode pursuit --backend kart --mcs-port /tmp/mcs --gnss-port /tmp/gnss --imu-port /tmp/imu "
                 "--arm --kill-switch-tested --duration 30"):
        Spec(emulator=("mcs", "gnss", "imu"), edit=shorter("--duration 30", "--duration 3")),
    ("emulate.md", "emulate --mcs-link /tmp/mcs --slcan-link /tmp/slcan"): EMULATED,
    ("emulate.md", "can-monitor --interface slcan --channel /tmp/slcan --check"): Spec(emulator=("mcs", "slcan")),
    ("emulate.md", "can-selftest --port /tmp/mcs --interface slcan --channel /tmp/slcan --yes"):
        Spec(emulator=("mcs", "slcan")),
    ("emulate.md", "emulate --gnss-link /tmp/gnss --gnss-fix rtcm"): EMULATED,
    ("ntrip.md", "ntrip sourcetable caster.example.org:2101 --origin 40.4372,-86.9447"): Spec(skip=CASTER),
    ("ntrip.md", "ntrip sourcetable caster.example.org --json"): Spec(skip=CASTER),
    ("ntrip.md", "ntrip sourcetable caster.example.org:2102 --tls"): Spec(skip=CASTER),
    ("ntrip.md", "record-waypoints --port /dev/ttyACM0 --ntrip ntrips://team@caster.example.org:2102/VRS "
                 "-o tracks/p.yaml"): Spec(skip=CASTER + " and the receiver on /dev/ttyACM0"),
    ("perception.md", "perceive IMAGE [--calibration NAME|FILE] [--tau T] [--overlay OUT.png] [--force] [--json]"):
        SYNOPSIS,
    ("perception.md", "perceive lap3/frame_0420.png --calibration mykart --overlay seen.png"):
        Spec(setup=both(frames("lap3/frame_0420.png", n=1), my_calibration)),
    ("perception.md", "bench perception [--size 640x360] [--frames N] [--calibration NAME|FILE] [--textures DIR]"):
        SYNOPSIS,
    ("preflight.md", "preflight --mcs-port /dev/ttyUSB0 --gnss-port /dev/ttyACM0 --imu-port /dev/ttyUSB1 "
                     "--interface socketcan --channel can0 --track purdue-gp"):
        Spec(skip=DEVICE.format("the MCS, receiver, IMU and CAN")),
    ("preflight.md", "preflight --mode reactive --mcs-port /dev/ttyUSB0 --camera 0 --kill-switch-tested --json"):
        Spec(skip=DEVICE.format("the MCS and the camera")),
    ("preflight.md", "preflight --mcs-port /dev/ttyUSB0 --gnss-port /dev/ttyACM0 --imu-port /dev/ttyUSB1 "
                     "--ntrip ntrip://me@caster.example.org:2101/VRS"): Spec(skip=CASTER + " and the kart"),
    ("preflight.md", "emulate --mcs-link /tmp/mcs --slcan-link /tmp/slcan --gnss-link /tmp/gnss --imu-link /tmp/imu"):
        EMULATED,
    ("preflight.md", "preflight --mcs-port /tmp/mcs --gnss-port /tmp/gnss --imu-port /tmp/imu --interface slcan "
                     "--channel /tmp/slcan --kill-switch-tested"):
        Spec(emulator=("mcs", "slcan", "gnss", "imu"), edit=plus("--duration", "2")),  # 5 s by default
    ("raceline-compare.md", "raceline compare TRACK LINE.csv [LINE.csv ...] [--vehicle NAME|FILE] [--step M]"):
        SYNOPSIS,
    ("raceline-compare.md", "raceline compare purdue-gp fastest.csv mincurv.csv --plot compare.png"):
        Spec(setup=both(run("optimize-raceline", "purdue-gp", "-o", "fastest.csv"),
                        run("optimize-raceline", "purdue-gp", "--method", "mincurv", "--format", "av4ev",
                            "-o", "mincurv.csv"))),
    ("raceline.md", "optimize-raceline TRACK [--vehicle NAME|FILE] [--step M] "
                    "[--method fastest|shortest|mincurv|mincurv-iter]"): SYNOPSIS,
    ("record-waypoints.md", "record-waypoints --port /dev/serial/by-id/usb-Septentrio-if00 --auto-close "
                            "-o tracks/purdue.yaml"): Spec(skip=DEVICE.format("the receiver")),
    ("record-waypoints.md", "record-waypoints --recover tracks/purdue.yaml.journal -o tracks/purdue.yaml"):
        Spec(setup=journal),
    ("record-waypoints.md", "record-waypoints --bag runs/20250601-140000-pursuit.mcap --auto-close "
                            "-o tracks/purdue.yaml"):
        Spec(setup=both(lambda cwd: (cwd / "runs").mkdir(),  # the drive's own log, as drive.md names them
                        run("drive", "--mode", "pursuit", "--laps", "1", "--log", "runs/20250601-140000-pursuit.mcap"))),
    ("record-waypoints.md", "record-waypoints --port /dev/ttyACM0 --ntrip "
                            "ntrip://team@caster.example.org:2101/VRS_RTCM3 --auto-close -o tracks/purdue.yaml"):
        Spec(skip=CASTER + " and the receiver"),
    ("record-waypoints.md", "record-waypoints --gpsd --rtcm-port /dev/ttyUSB1 --ntrip "
                            "ntrips://team@caster.example.org:2102/VRS -o tracks/p.yaml"):
        Spec(skip=CASTER + ", gpsd and the receiver"),
    ("record-waypoints.md", "record-waypoints --gpsd --what left --half-width 2.7 --auto-close "
                            "-o tracks/purdue-left.yaml"):
        Spec(skip="gpsd at 127.0.0.1:2947 and a receiver (tests/gnss/test_real_gpsd.py records through the real "
                  "gpsd, on a port of its own)"),
    ("drive.md", "drive --mode reactive --realtime --foxglove 8765 --foxglove-legacy 8766"): Spec(edit=free_ports),
    ("record-waypoints.md", "record-waypoints --sim --realtime --auto-close -o /tmp/sim.yaml"):
        Spec(edit=shorter("--realtime ", "")),  # the lap at receiver speed takes two minutes
    ("record-waypoints.md", "record-waypoints --bag run.mcap --topic /gnss/fix -o tracks/from-bag.yaml --json"):
        Spec(setup=run("drive", "--mode", "pursuit", "--laps", "1", "--log", "run.mcap")),
    ("track.md", "track import --left outer.csv --right inner.csv --origin 40.437687525,-86.944410401,172.91 "
                 "-o tracks/today.yaml"): Spec(setup=surveys),
    ("track.md", "track show today --plot today.png"):
        Spec(setup=both(surveys, run("track", "import", "--left", "outer.csv", "--right", "inner.csv", "--origin",
                                     "40.437687525,-86.944410401,172.91", "-o", "tracks/today.yaml"))),
    ("tune-grass.md", "tune-grass IMAGES... [--masks DIR] [--calibration NAME|FILE] [--range -30:80[:STEP]] "
                      "[--tau T]"): SYNOPSIS,
    ("tune-grass.md", "drive --mode reactive --duration 20 --log r.mcap"):
        Spec(edit=shorter("--duration 20", "--duration 5")),
    ("tune-grass.md", "tune-grass r.mcap --calibration oakd-bev -o calibrations/mykart.yaml --sheet sheet.png"):
        Spec(setup=run("drive", "--mode", "reactive", "--duration", "5", "--log", "r.mcap")),
    ("tune-grass.md", "tune-grass frames/ --masks masks/ -o calibrations/mykart.yaml"):
        Spec(setup=frames("frames", "masks")),
    ("tune-grass.md", "tune-grass frames/ --sheet sheet.png -o calibrations/mykart.yaml"): Spec(setup=frames("frames")),
    ("tune-grass.md", "tune-grass cloudy/*.png --masks cloudy-masks/ --range -20:20 -o calibrations/mykart-cloud.yaml "
                      "--exposure-us 12000 --white-balance 6500"): Spec(setup=frames("cloudy", "cloudy-masks")),
    # ROS 2 (issue 20): the old recording is written first; the drive's lap is shortened
    ("ros2.md", "log info rosbag2_2024_06_01-14_00_00"): Spec(setup=old_recording),
    ("ros2.md", "laps rosbag2_2024_06_01-14_00_00 --track purdue-gp"): Spec(setup=old_recording_of_a_lap),
    ("ros2.md", "laps rosbag2_2024_06_01-14_00_00 run.mcap --track purdue-gp --topic gnss=/navsatfix/use"):
        Spec(setup=old_recording_of_a_lap),
    ("ros2.md", "record-waypoints --bag rosbag2_2024_06_01-14_00_00 -o tracks/purdue-2024.yaml"):
        Spec(setup=old_recording),
    ("ros2.md", "tune-grass rosbag2_2024_06_01-14_00_00 --topic camera=/color/image --sheet sheet.png -o "
                "calibrations/mykart.yaml"): Spec(setup=old_recording),
    ("ros2.md", "drive --mode pursuit --backend replay --input rosbag2_2024_06_01-14_00_00 --log replay.mcap"):
        Spec(setup=old_recording),
    ("ros2.md", "drive --mode pursuit --laps 1 --log run.mcap --log-ros2 run_ros2.mcap"):
        Spec(edit=shorter("--laps 1", "--duration 5")),
    ("ros2.md", "log export run.mcap --ros2 -o run_export.mcap"):
        Spec(setup=run("drive", "--mode", "pursuit", "--duration", "3", "--log", "run.mcap")),
}
EXAMPLES = collect()


def _paths(argv: list[str], cwd: Path) -> list[str]:
    """``/tmp/`` is the test's folder; ``../shared/data`` the data folder beside the repository."""
    return [a.replace("/tmp/", f"{cwd}/").replace("../shared/data", str(SHARED)) for a in argv]


def _emulate(kart, names: tuple[str, ...], cwd: Path) -> None:
    """The software kart (the tests' emulator) with its ptys linked at ``cwd/NAME``, as ``emulate --NAME-link``."""
    emu = kart(**kart_config(pose="gnss" in names))
    ports = {"mcs": emu.mcs_port, "slcan": emu.slcan_port, "gnss": emu.gnss_port, "imu": emu.imu_port}
    for name in names:
        (cwd / name).symlink_to(ports[name])


def test_every_line_is_collected_and_the_table_names_only_lines_that_are_there():
    keys = {(e.doc, e.key) for e in EXAMPLES}
    assert len(EXAMPLES) >= 50 and len(keys) == len(EXAMPLES)  # one entry a line: no two alike
    assert not [k for k in TABLE if k not in keys], "table entries that name no line of the docs"


@pytest.mark.parametrize("ex", EXAMPLES, ids=[f"{e.doc}:{e.line}" for e in EXAMPLES])
def test_the_docs_example_runs_as_written(ex: Example, tmp_path, kart, monkeypatch):
    spec = TABLE.get((ex.doc, ex.key), Spec())
    if spec.skip:
        pytest.skip(spec.skip)
    monkeypatch.chdir(tmp_path)  # relative names in the line are in the empty folder
    if spec.setup is not None:
        spec.setup(tmp_path)
    if spec.emulator:
        _emulate(kart, spec.emulator, tmp_path)
    argv = spec.edit(ex.argv) if spec.edit is not None else ex.argv
    r = run_cli(_paths(argv, tmp_path), cwd=tmp_path)
    assert r.code == spec.exit, f"{ex.doc}:{ex.line}: av4ev {' '.join(argv)}\n{r.err[-2000:]}"
