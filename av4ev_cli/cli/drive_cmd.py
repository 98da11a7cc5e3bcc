"""``av4ev drive``: the driving loop, pursuit or reactive, on the simulated kart (default), logged to MCAP.

The command parses and checks its options into a :class:`~av4ev_cli.session.drive_request.DriveRequest`;
:mod:`av4ev_cli.session.drive_session` builds the run; :mod:`av4ev_cli.cli.drive_view` is the terminal.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Any

import typer

from av4ev_cli.cli import device_options as devices
from av4ev_cli.cli.drive_view import LiveView, TerminalOperator, arm_at_terminal, drive_with_view, print_summary
from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.ntrip_options import GGA_INTERVAL, NTRIP, NTRIP_VERSION, corrections_config, rtcm_port_option
from av4ev_cli.cli.options import JSON, PLOT, Mode, check_plot, distinct_devices, positive, run_output, seconds
from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.session.drive_request import DriveRequest, KartRequest

__all__ = ["Backend", "LiveView", "drive", "parse_host_port"]

MAX_DRIVE_S = 86400.0  # --duration: a day
MAX_PREFLIGHT_S = 600.0
POSE_FLAGS = "--gnss-port/--gpsd/--imu-port"
Address = tuple[str, int]  # (host, port) of a live server


class Backend(StrEnum):
    """``--backend``: what the loop drives."""

    sim = "sim"
    kart = "kart"
    replay = "replay"


def drive(
    mode: Mode = typer.Option(..., "--mode", case_sensitive=False, help="pursuit (follow the race line on GNSS + IMU) or reactive "
                             "(follow the gap in the camera's grass scan)."),
    track: str = devices.track(),
    raceline: Path = devices.raceline("Race line CSV (TUM from optimize-raceline, or x,y,v). Default: the track's "
                                      "race line, else optimised now."),
    vehicle: str = devices.VEHICLE,
    calibration: str = devices.calibration("reactive"),
    config: Path = devices.drive_config("Drive config YAML (docs/drive.md); options below override it."),
    backend: Backend = typer.Option(Backend.sim, "--backend", case_sensitive=False,
                                    help="sim (default), kart (the real kart), replay."),
    input_: Path = typer.Option(None, "--input", metavar="FILE.mcap", help="Log to replay (--backend replay): a --log-raw log, or a ROS 2 recording (rosbag2 folder, .db3, ROS 2 MCAP) with /navsatfix, /imu/data, /drive_info_from_nucleo, /color/image."),
    mcs_port: str = devices.mcs_port("--backend kart"),
    gnss_port: str = devices.gnss_port("--backend kart, pursuit"),
    gnss_baud: int = devices.GNSS_BAUD,
    gpsd_server: str = devices.gpsd("--backend kart, pursuit"),
    imu_port: str = devices.imu_port("--backend kart, pursuit"),
    camera: str = devices.camera("--backend kart, reactive"),
    arm: bool = typer.Option(False, "--arm", help="Arm at once, without asking (--backend kart; the emulator, "
                             "or the kart on stands). Otherwise the operator types ARM."),
    kill_switch_tested: bool = devices.kill_switch_tested("--backend kart; otherwise asked at the terminal"),
    preflight_duration: float = typer.Option(None, "--preflight-duration", metavar="S",
                                             help="--backend kart: listen S seconds (default 5) to every device "
                                                  "before arming (av4ev preflight's checks)."),
    skip_preflight: bool = typer.Option(False, "--skip-preflight", help="--backend kart: arm even when a preflight "
                                        "check fails (the failures and this override go into the log)."),
    ntrip_url: str = NTRIP,
    ntrip_version: int = NTRIP_VERSION,
    rtcm_port: str = rtcm_port_option("--gnss-port"),
    gga_interval: float = GGA_INTERVAL,
    laps: int = typer.Option(3, "--laps", min=1, help="Stop after this many laps."),
    duration: float = typer.Option(None, "--duration", metavar="S", help="Stop after S seconds instead of laps."),
    max_speed: float = typer.Option(None, "--max-speed", metavar="MPS",
                                    help="Hard speed cap, applied after every controller (default: the vehicle's)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the simulator's noise (runs repeat exactly; 0 or more)."),
    realtime: bool = typer.Option(False, "--realtime", help="Run the simulator at wall-clock speed."),
    log: Path = typer.Option(None, "--log", metavar="FILE.mcap", dir_okay=False,
                             help="MCAP log to write (default: runs/<timestamp>.mcap)."),
    log_raw: bool = typer.Option(False, "--log-raw", help="Log every input at full rate (IMU, GNSS, every camera "
                                 "frame uncompressed), so --backend replay can rerun the run exactly."),
    topic: list[str] = typer.Option(None, "--topic", metavar="ROLE=/NAME",
                                    help="--backend replay of a ROS 2 recording: the topic of a role (gnss, imu, "
                                         "feedback, camera) instead of its default (docs/ros2.md). Repeatable."),
    log_ros2: Path = typer.Option(None, "--log-ros2", metavar="FILE.mcap", dir_okay=False,
                                  help="Also write the run as a ROS 2 bag (what av4ev log export --ros2 makes of "
                                       "the log), for ros2 bag play."),
    foxglove: str = typer.Option(None, "--foxglove", metavar="[HOST:]PORT",
                                 help="Also serve the log's channels live to Foxglove (WebSocket; host default "
                                      "127.0.0.1, e.g. 8765)."),
    foxglove_legacy: str = typer.Option(None, "--foxglove-legacy", metavar="[HOST:]PORT",
                                        help="Also serve viewers that ask for the older foxglove.websocket.v1 "
                                             "(Foxglove Studio's open-source releases, Lichtblick before December "
                                             "2025): a relay to the live server (docs/drive.md)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --log, --log-ros2 or --plot file."),
    plot: Path = PLOT,
    sim_fault: list[str] = typer.Option(None, "--sim-fault", metavar="SPEC",
                                        help="Inject a fault: gnss-dropout@T:D, gnss-float@T:D, camera-freeze@T:D, imu-bias@T:RAD, "
                                             "mcs-silent@T:D, sensor-nan@T:D (seconds). Repeatable."),
    json_out: bool = JSON,
) -> int:
    """Drive the kart round the track: pursuit or reactive, on the simulator (or replay a --log-raw log).

    Every run writes an MCAP log (open it in Foxglove). Stops (speed 0, steering held) when a
    sensor the mode needs goes stale, the loop misses deadlines, or the kart leaves the geofence.

    Examples:
      av4ev drive --mode reactive
      av4ev drive --mode pursuit --laps 1 --plot run.png --json
      av4ev drive --mode pursuit --sim-fault gnss-dropout@20:2
      av4ev drive --mode pursuit --backend replay --input runs/raw.mcap --log again.mcap
      av4ev drive --mode pursuit --laps 1 --log run.mcap --log-ros2 run_ros2.mcap
      av4ev drive --mode pursuit --backend kart --mcs-port /dev/ttyUSB0 --gnss-port /dev/ttyACM0 --imu-port /dev/ttyUSB1
      av4ev drive --mode pursuit --backend kart --mcs-port /dev/ttyUSB0 --gnss-port /dev/ttyACM0 \\
          --ntrip ntrip://me@caster.example.org:2101/VRS
    """
    env = get_env()
    kart = _kart_request(env, mode, backend, dict(mcs_port=mcs_port, gnss_port=gnss_port, gnss_baud=gnss_baud,
                                                  gpsd=gpsd_server, imu_port=imu_port, camera=camera),
                         arm=arm, kill_switch_tested=kill_switch_tested, preflight_duration=preflight_duration,
                         skip_preflight=skip_preflight, sim_fault=sim_fault,
                         ntrip=(ntrip_url, ntrip_version, rtcm_port, gga_interval))
    if backend == "replay" and input_ is None:
        raise InputError("--backend replay needs --input FILE.mcap (a log recorded with --log-raw, or a ROS 2 recording)", "--input")
    if backend != "replay" and input_ is not None:
        raise InputError("only with --backend replay", "--input")
    if topic and backend != "replay":
        raise InputError("only with --backend replay (a ROS 2 recording)", "--topic")
    replay_topics = _replay_topics(topic or [])
    if duration is not None:
        seconds(duration, "--duration", MAX_DRIVE_S)
    serve = None if foxglove is None else parse_host_port(foxglove, "--foxglove")
    legacy = None if foxglove_legacy is None else parse_host_port(foxglove_legacy, "--foxglove-legacy")
    if max_speed is not None:
        positive(max_speed, "--max-speed")
    request = DriveRequest(mode.value, backend.value, track, raceline, vehicle, calibration, config, input_, kart,
                           laps, duration, max_speed, seed, realtime, log_raw, tuple(sim_fault or ()),
                           log_ros2=log_ros2, replay_topics=replay_topics)
    summary = _drive(env, request, log, plot, force, (serve, legacy), json_out)
    if json_out:
        env.print_json(summary)
    else:
        print_summary(env, summary)
    return ExitStatus.OK


def _replay_topics(values: list[str]) -> tuple[tuple[str, str], ...]:
    """``--topic ROLE=/name`` values -> ((role, topic), ...); InputError (``topic``) for a bad one."""
    from av4ev_cli.drive.replay_ros2 import ROLES
    from av4ev_cli.log.recording import parse_topics

    return tuple(parse_topics(values, None, ROLES).items())


def _serve_live(env: Environment, log: Any, serve: Address | None, legacy: Address | None) -> None:
    """The live server (``--foxglove``; on a free local port when only ``--foxglove-legacy`` asks for it) and the
    relay for older viewers."""
    if serve is None and legacy is None:
        return
    host, port = serve or ("127.0.0.1", 0)
    port = log.serve(host, port)
    if serve is not None:
        env.info(f"Foxglove: open ws://{host}:{port} (Open connection, Foxglove WebSocket)")
    if legacy is not None:
        relay_port = log.relay_legacy(*legacy)
        env.info(f"Foxglove, older viewers (foxglove.websocket.v1): open ws://{legacy[0]}:{relay_port}")


def _drive(env: Environment, request: DriveRequest, log: Path | None, plot: Path | None, force: bool,
           live: tuple[Address | None, Address | None], json_out: bool) -> dict[str, Any]:
    """Open the files, check the outputs, build the session, arm (the kart), drive; the summary."""
    from av4ev_cli.files import check_output
    from av4ev_cli.session.drive_files import open_drive_files
    from av4ev_cli.session.drive_session import build_drive_session

    operator = TerminalOperator(env, json_out)
    files = open_drive_files(request, env.search, operator)
    inputs = files.inputs(request)
    log_path = run_output(env.cwd or Path.cwd(), log, request.mode, ".mcap", inputs=inputs, force=force)
    if plot is not None:
        check_plot(plot, inputs=[*inputs, log_path], force=force)
    if request.log_ros2 is not None:
        check_output(request.log_ros2, inputs=[*inputs, log_path, plot], force=force,
                     where=f"--log-ros2 {request.log_ros2}")
    with build_drive_session(request, files, log_path, operator) as session:
        if session.arm is not None:
            arm_at_terminal(env, session.arm, request.kart is not None and request.kart.auto_rearm)
        _serve_live(env, session.log, *live)
        result = drive_with_view(env, session, request.mode, request.backend, json_out)
    return session.summary(result, plot)


def _refuse_kart_options(devices: dict[str, Any], arm: bool, kill_switch_tested: bool,
                         preflight_duration: float | None, skip_preflight: bool, ntrip_url: str | None,
                         rtcm_port: str | None) -> None:
    """Off the kart: no device, arming, preflight or corrections option."""
    pose = any(devices[k] is not None for k in ("gnss_port", "gpsd", "imu_port"))
    if devices["mcs_port"] is not None or devices["camera"] is not None or arm or pose:
        raise InputError("only with --backend kart", f"--mcs-port/--camera/--arm/{POSE_FLAGS}")
    if (skip_preflight or kill_switch_tested or preflight_duration is not None or ntrip_url is not None
            or rtcm_port is not None):
        raise InputError("only with --backend kart",
                         "--skip-preflight/--kill-switch-tested/--preflight-duration/--ntrip/--rtcm-port")


def _check_kart_devices(env: Environment, mode: str, devices: dict[str, Any], arm: bool, sim_fault: list[str] | None,
                        ntrip_url: str | None, rtcm_port: str | None) -> None:
    """On the kart: the MCS; reactive a camera and no pose sensor; pursuit one GNSS source; arming at a terminal."""
    if devices["mcs_port"] is None:
        raise InputError("--backend kart needs --mcs-port DEVICE", "--backend kart")
    if mode == "reactive":
        if devices["camera"] is None:
            raise InputError("reactive on the kart needs --camera INDEX|URL|FILE", "--backend kart")
        if any(devices[k] is not None for k in ("gnss_port", "gpsd", "imu_port")):
            raise InputError("only with --mode pursuit", POSE_FLAGS)
        if ntrip_url is not None or rtcm_port is not None:
            raise InputError("only with --mode pursuit (reactive on the kart reads no GNSS)", "--ntrip/--rtcm-port")
    else:
        if (devices["gnss_port"] is None) == (devices["gpsd"] is None):
            raise InputError("pursuit on the kart needs one GNSS source: --gnss-port DEVICE or --gpsd HOST:PORT",
                             "--backend kart")
        if devices["gnss_baud"] <= 0:
            raise InputError(f"must be > 0, got {devices['gnss_baud']}", "--gnss-baud")
    if sim_fault:
        raise InputError("faults are injected in the simulator only", "--sim-fault")
    if not arm and not env.stdin_is_terminal:
        raise InputError("the kart is armed by the operator on a terminal (type ARM), or with --arm", "--arm")


def _kart_request(env: Environment, mode: str, backend: str, devices: dict[str, Any], *, arm: bool,
                  kill_switch_tested: bool, preflight_duration: float | None, skip_preflight: bool,
                  sim_fault: list[str] | None, ntrip: tuple[str | None, int, str | None, float]) -> KartRequest | None:
    """The kart's devices, arming, preflight and corrections, checked; None off the kart (where they are refused)."""
    ntrip_url, ntrip_version, rtcm_port, gga_interval = ntrip
    if backend != "kart":
        _refuse_kart_options(devices, arm, kill_switch_tested, preflight_duration, skip_preflight, ntrip_url,
                             rtcm_port)
        return None
    _check_kart_devices(env, mode, devices, arm, sim_fault, ntrip_url, rtcm_port)
    duration_s = seconds(5.0 if preflight_duration is None else preflight_duration, "--preflight-duration",
                         MAX_PREFLIGHT_S)
    distinct_devices([("--mcs-port", devices["mcs_port"]), ("--gnss-port", devices["gnss_port"]),
                      ("--imu-port", devices["imu_port"]), ("--rtcm-port", rtcm_port), ("--camera", devices["camera"])],
                     may_share=[("--gnss-port", "--rtcm-port")])
    corrections = corrections_config(ntrip_url, ntrip_version, rtcm_port, gga_interval,
                                     receiver_port=devices["gnss_port"], gpsd=devices["gpsd"],
                                     baud=devices["gnss_baud"], receiver_flag="--gnss-port",
                                     command="drive --backend kart")
    return KartRequest(**devices, auto_rearm=arm, kill_switch_tested=kill_switch_tested,
                       preflight_duration_s=duration_s, skip_preflight=skip_preflight, corrections=corrections)


def parse_host_port(text: str, where: str) -> tuple[str, int]:
    """``[HOST:]PORT`` -> (host, port); the host defaults to 127.0.0.1, port 0 picks a free one."""
    from av4ev_cli.netaddr import parse_host_port as parse

    return parse(text, None, where, default_host="127.0.0.1", min_port=0)
