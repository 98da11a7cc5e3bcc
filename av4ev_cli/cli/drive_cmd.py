"""``av4ev drive``: the driving loop, pursuit or reactive, on the simulated kart (default), logged to MCAP."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import Any

import typer

from av4ev_cli.cli import device_options as devices
from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.ntrip_options import GGA_INTERVAL, NTRIP, NTRIP_VERSION, corrections_config, rtcm_port_option
from av4ev_cli.cli.options import JSON, PLOT, Mode, as_flags, distinct_devices, positive, run_output, seconds
from av4ev_cli.errors import ExitStatus, InputError

MAX_DRIVE_S = 86400.0  # --duration: a day
MAX_PREFLIGHT_S = 600.0
NTRIP_TOPIC = "/ntrip/event"  # the log's channel of the caster's drops and reconnects (with --ntrip)


class Backend(StrEnum):
    """``--backend``: what the loop drives."""

    sim = "sim"
    kart = "kart"
    replay = "replay"


def drive(
    mode: Mode = typer.Option(..., "--mode", case_sensitive=False, help="pursuit (follow the race line on GNSS + IMU) or reactive "
                             "(follow the gap in the camera's grass scan)."),
    track: str = typer.Option("purdue-gp", "--track", help="Track name or YAML file."),
    raceline: Path = typer.Option(None, "--raceline", metavar="CSV", dir_okay=False,
                                  help="Race line CSV (TUM from optimize-raceline, or x,y,v). Default: the track's "
                                       "race line, else optimised now."),
    vehicle: str = devices.VEHICLE,
    calibration: str = typer.Option("oakd-bev", "--calibration", help="BEV calibration name or path (reactive)."),
    config: Path = typer.Option(None, "--config", dir_okay=False, help="Drive config YAML (docs/drive.md); "
                                "options below override it."),
    backend: Backend = typer.Option(Backend.sim, "--backend", case_sensitive=False,
                                    help="sim (default), kart (the real kart), replay."),
    input_: Path = typer.Option(None, "--input", metavar="FILE.mcap", help="Log to replay (--backend replay)."),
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
    foxglove: str = typer.Option(None, "--foxglove", metavar="[HOST:]PORT",
                                 help="Also serve the log's channels live to Foxglove (WebSocket; host default "
                                      "127.0.0.1, e.g. 8765)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --log or --plot file."),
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
      av4ev drive --mode pursuit --backend kart --mcs-port /dev/ttyUSB0 --gnss-port /dev/ttyACM0 --imu-port /dev/ttyUSB1
      av4ev drive --mode pursuit --backend kart --mcs-port /dev/ttyUSB0 --gnss-port /dev/ttyACM0 \\
          --ntrip ntrip://me@caster.example.org:2101/VRS
    """
    env = get_env()
    pose_opts = {"--gnss-port": gnss_port, "--gpsd": gpsd_server, "--imu-port": imu_port}
    if backend == "kart":
        if mcs_port is None:
            raise InputError("--backend kart needs --mcs-port DEVICE", "--backend kart")
        if mode == "reactive":
            if camera is None:
                raise InputError("reactive on the kart needs --camera INDEX|URL|FILE", "--backend kart")
            if any(v is not None for v in pose_opts.values()):
                raise InputError("only with --mode pursuit", "--gnss-port/--gpsd/--imu-port")
            if ntrip_url is not None or rtcm_port is not None:
                raise InputError("only with --mode pursuit (reactive on the kart reads no GNSS)", "--ntrip/--rtcm-port")
        else:
            if (gnss_port is None) == (gpsd_server is None):
                raise InputError("pursuit on the kart needs one GNSS source: --gnss-port DEVICE or --gpsd HOST:PORT",
                                 "--backend kart")
            if gnss_baud <= 0:
                raise InputError(f"must be > 0, got {gnss_baud}", "--gnss-baud")
        if sim_fault:
            raise InputError("faults are injected in the simulator only", "--sim-fault")
        if not arm and not env.stdin_is_terminal:
            raise InputError("the kart is armed by the operator on a terminal (type ARM), or with --arm", "--arm")
        preflight_duration = seconds(5.0 if preflight_duration is None else preflight_duration,
                                     "--preflight-duration", MAX_PREFLIGHT_S)
    elif mcs_port is not None or camera is not None or arm or any(v is not None for v in pose_opts.values()):
        raise InputError("only with --backend kart", "--mcs-port/--camera/--arm/--gnss-port/--gpsd/--imu-port")
    elif (skip_preflight or kill_switch_tested or preflight_duration is not None or ntrip_url is not None
          or rtcm_port is not None):
        raise InputError("only with --backend kart",
                         "--skip-preflight/--kill-switch-tested/--preflight-duration/--ntrip/--rtcm-port")
    corr_cfg = None
    if backend == "kart":
        distinct_devices([("--mcs-port", mcs_port), ("--gnss-port", gnss_port), ("--imu-port", imu_port),
                          ("--rtcm-port", rtcm_port), ("--camera", camera)], may_share=[("--gnss-port", "--rtcm-port")])
        corr_cfg = corrections_config(ntrip_url, ntrip_version, rtcm_port, gga_interval, receiver_port=gnss_port,
                                      gpsd=gpsd_server, baud=gnss_baud, receiver_flag="--gnss-port",
                                      command="drive --backend kart")
    if backend == "replay" and input_ is None:
        raise InputError("--backend replay needs --input FILE.mcap (a log recorded with --log-raw)", "--input")
    if backend != "replay" and input_ is not None:
        raise InputError("only with --backend replay", "--input")
    if duration is not None:
        seconds(duration, "--duration", MAX_DRIVE_S)
    serve = None if foxglove is None else parse_host_port(foxglove, "--foxglove")
    if max_speed is not None:
        positive(max_speed, "--max-speed")

    import av4ev_cli
    from av4ev_cli.drive.drive_config import load_drive_config
    from av4ev_cli.drive.loop import DriveSetup, run
    from av4ev_cli.drive.race_line import race_line_for
    from av4ev_cli.files import check_output
    from av4ev_cli.perception.calibration import load_calibration
    from av4ev_cli.resources import open_track, open_vehicle
    from av4ev_cli.sim.faults import Faults, parse_fault
    from av4ev_cli.sim.sim_backend import make_sim_backend

    faults = Faults(tuple(parse_fault(s, "--sim-fault") for s in (sim_fault or [])))
    samples = None
    if backend == "replay":
        from av4ev_cli.drive.replay import load_raw_log, recorded_config

        raw = load_raw_log(input_)
        if raw.warning:
            env.warn(raw.warning)  # a log cut short replays up to the cut
        samples, rec_meta = raw.samples, raw.meta
        cfg = load_drive_config(config) if config is not None else (recorded_config(rec_meta) or
                                                                    load_drive_config(None))
    else:
        cfg = load_drive_config(config)
    t = open_track(track, env.search("tracks"))
    veh = open_vehicle(vehicle, env.search("calibrations"))
    cal_path = env.search("calibrations").resolve(calibration, "calibration")
    cal = load_calibration(cal_path)
    cap = min(v for v in (max_speed, cfg.max_speed_mps, veh.max_speed_mps) if v is not None)
    inputs = [t.path, raceline, config, cal_path, input_, veh_path(env, vehicle)]
    log = run_output(env.cwd or Path.cwd(), log, mode, ".mcap", inputs=inputs, force=force)
    if plot is not None:
        check_output(plot, inputs=[*inputs, log], force=force, where=f"--plot {plot}")

    with env.status("preparing the race line..."), as_flags({"max_speed_mps": "--max-speed"}):
        line, source = race_line_for(t, veh, raceline, cap)
    from av4ev_cli.log.run_log import RunLog

    meta = {"av4ev_version": av4ev_cli.__version__, "seed": str(seed), "mode": mode, "backend": backend,
            "track": t.name, "raceline_source": source, "vehicle": veh.name, "calibration": cal.name,
            "max_speed_mps": str(cap), "laps": str(laps), "duration_s": str(duration),
            "sim_faults": ",".join(sim_fault or []), "config_json": json.dumps(cfg.model_dump())}
    from av4ev_cli.files import read_input_bytes

    attach_max = 64 * 1024 * 1024  # every file the run used goes into its log; none is near this
    attachments = [(f"{kind}/{p.name}", "application/yaml", read_input_bytes(p, "an input file", attach_max))
                   for kind, p in (("track", t.path), ("vehicle", veh_path(env, vehicle)), ("calibration", cal_path),
                                   ("config", config)) if p is not None and Path(p).is_file()]
    if raceline is not None:
        attachments.append((f"raceline/{Path(raceline).name}", "text/csv",
                            read_input_bytes(raceline, "a race line CSV", attach_max)))
    geo = None
    if t.origin is not None:
        from av4ev_cli.geo import local_to_geodetic

        origin, proj = t.origin, t.projection

        def geo(x: float, y: float) -> tuple[float, float, float]:
            lat, lon, alt = local_to_geodetic(x, y, 1.0, origin, proj)
            return float(lat), float(lon), float(alt)

    if input_ is not None:
        meta["replay_of"] = str(input_)
    be: Any
    perception: Any
    corr: Any = None
    preflight: dict[str, Any] = {}
    if backend == "kart":
        from av4ev_cli.drive.kart_backend import KartBackend
        from av4ev_cli.drive.kart_pose import PoseConfig

        if mode == "pursuit":
            t.require_origin("pursuit on the kart (GNSS fixes to the track's frame)")
        if corr_cfg is not None:
            from av4ev_cli.cli import ntrip_options
            from av4ev_cli.gnss.corrections import Corrections

            corr = Corrections(corr_cfg)
            ntrip_options.start(corr)  # the corrections flow from now to the end of the run
        try:
            preflight = _preflight(env, mode, t, line, veh, cal, cfg, config, corr, json_out, skip_preflight,
                                   kill_switch_tested, preflight_duration, log.parent,
                                   dict(mcs_port=mcs_port, gnss_port=gnss_port, gnss_baud=gnss_baud, gpsd=gpsd_server,
                                        imu_port=imu_port, camera=camera))
            pose = None
            if mode == "pursuit":
                assert t.origin is not None
                pose = PoseConfig(t.origin, t.projection, veh.gnss.heading_offset_deg, gnss_port=gnss_port,
                                  gnss_baud=gnss_baud, gpsd=gpsd_server, imu_port=imu_port, corrections=corr)
            with as_flags({"mcs_port": "--mcs-port", "camera": "--camera", "port": "--gnss-port",
                           "baud": "--gnss-baud", "server": "--gpsd", "imu_port": "--imu-port"}):
                be = KartBackend(mcs_port, camera, auto_rearm=arm, pose=pose)
        except BaseException:
            if corr is not None:
                corr.stop()
            raise
        perception = None
        if mode == "reactive":
            from av4ev_cli.perception.pipeline import Perception

            cam = be.camera
            assert cam is not None
            try:
                perception = Perception(cal, cam.width or cfg.sim.camera_width_px,
                                        cam.height or cfg.sim.camera_height_px)
            except BaseException:
                _close_kart(be, corr)
                raise
    elif samples is not None:
        from av4ev_cli.drive.replay import ReplayBackend
        from av4ev_cli.perception.pipeline import Perception

        be = ReplayBackend(samples)
        perception = Perception(cal, cfg.sim.camera_width_px, cfg.sim.camera_height_px) if mode == "reactive" else None
    else:
        be, perception = make_sim_backend(mode, t, line, veh, cal, cfg, seed, faults)
    setup = DriveSetup(mode, t, line, veh, cfg, laps=laps, duration_s=duration, max_speed_mps=cap,
                       perception=perception, realtime=realtime, log_raw=log_raw)
    if backend == "kart":
        meta.update({"preflight_json": json.dumps(preflight), "skip_preflight": str(skip_preflight).lower(),
                     "preflight_failed": ",".join(preflight.get("failed", [])),
                     "kill_switch_tested": str(preflight.get("kill_switch_tested", False)).lower(),
                     "ntrip": "" if corr is None else corr.label})
    try:
        rl = RunLog(log, meta, attachments, image_hz=cfg.sim.image_log_hz, raw=log_raw,
                    extra_topics=None if corr is None else {NTRIP_TOPIC: "av4ev.NtripEvent"})
    except BaseException:  # no log, no run: close the kart's links and the corrections
        _close_kart(be, corr)
        raise
    try:
        if backend == "kart":
            _arm(env, be, arm)
        if serve is not None:
            port = rl.serve(*serve)
            env.info(f"Foxglove: open ws://{serve[0]}:{port} (Open connection, Foxglove WebSocket)")
        with LiveView(env, mode, backend, enabled=env.is_terminal and not json_out, corrections=corr) as view, \
                SpaceBar(env, enabled=env.is_terminal, on_rearm=getattr(be, "arm", None)) as space:
            def status(st: dict) -> None:
                if corr is not None:  # the caster's drops and reconnects: in the log, and said
                    for ev in corr.events():
                        rl.record(NTRIP_TOPIC, st["t_s"], {"kind": ev.kind, "message": ev.message})
                        view.ntrip_note = ev.message
                        if not view.enabled:
                            env.warn(ev.message)
                view.update(st)

            result = run(setup, be, rl, geo, should_stop=space.pressed, status=status)
    finally:
        try:
            if hasattr(be, "close"):
                be.close()  # the loop has sent its stops; close the MCS link and the camera
        finally:
            try:
                if corr is not None:
                    corr.stop()
            finally:
                rl.close()
    summary = result.summary
    if backend == "kart":
        summary["preflight"] = {"ok": preflight.get("ok"), "failed": preflight.get("failed", []),
                                "skipped_failures": skip_preflight and not preflight.get("ok", True)}
    if corr is not None:
        summary["ntrip"] = corr.report()
    summary["raceline_source"] = source
    summary["seed"] = seed
    summary["log_path"] = str(log)
    if plot is not None:
        from av4ev_cli.drive.run_plot import plot_run

        plot_run(result, t, line, plot)
        summary["plot"] = str(plot)
    if json_out:
        env.print_json(summary)
        return ExitStatus.OK
    _print_summary(env, summary)
    return ExitStatus.OK


def _close_kart(be: Any, corr: Any) -> None:
    """Close the back end's links (nothing was armed) and stop the corrections."""
    try:
        if hasattr(be, "close"):
            be.close()
    finally:
        if corr is not None:
            corr.stop()


def _preflight(env: Any, mode: str, t: Any, line: Any, veh: Any, cal: Any, cfg: Any, config: Path | None, corr: Any,
               json_out: bool, skip: bool, kill_switch_tested: bool, duration_s: float, log_dir: Path,
               devices: dict[str, Any]) -> dict[str, Any]:
    """``av4ev preflight``'s checks on the devices the drive will use, before anything is armed.

    A FAIL refuses to go on (WorkFailed, exit 1: nothing was sent but neutral) unless ``skip``;
    returns the verdict (with the operator's kill-switch answer) for the log.
    """
    from av4ev_cli.cli.preflight_cmd import FLAGS, kill_switch_answer, print_result
    from av4ev_cli.errors import WorkFailed
    from av4ev_cli.preflight import PreflightConfig, run_preflight

    answer = kill_switch_answer(env, kill_switch_tested, may_ask=True)
    files = {"track": lambda: t, "vehicle": lambda: veh, "calibration": lambda: cal, "drive config": lambda: cfg}
    pcfg = PreflightConfig(mode=mode, duration_s=duration_s, kill_switch_tested=answer != "no", track=t, raceline=line,
                           vehicle=veh, calibration=cal, geofence_margin_m=cfg.safety.geofence_margin_m, files=files,
                           log_dir=log_dir, corrections=corr, **devices)
    if not json_out:
        env.info(f"preflight: listening for {duration_s:g} s before arming ...")
    with as_flags(FLAGS):
        res = run_preflight(pcfg)
    verdict = {**res.as_json(), "kill_switch_tested": answer != "no", "kill_switch_answer": answer,
               "config": str(config) if config is not None else None}
    if not json_out or not res.ok:
        print_result(env, res)
    if not res.ok:
        if not skip:
            raise WorkFailed(f"preflight failed ({', '.join(res.as_json()['failed'])}): not armed, nothing but "
                             "neutral was sent to the kart; fix them (the table above says how), or give "
                             "--skip-preflight to drive anyway")
        env.warn(f"preflight failed ({', '.join(res.as_json()['failed'])}); --skip-preflight: driving anyway, "
                 "and the log says so")
    return verdict


def _arm(env, be, at_once: bool) -> None:
    """Nothing goes to the MCS until the operator arms (or --arm)."""
    if not at_once:
        answer = env.ask("[bold]The kart will drive.[/bold] Kill switch in hand? Type ARM and press Enter "
                         "(anything else aborts): ")
        if answer.strip() != "ARM":
            raise InputError("not armed; nothing was sent to the kart", "--backend kart")
    be.arm()
    env.info("armed")


class SpaceBar:
    """On a terminal, the space bar (or q) stops the kart at once: a thread reads single keys from stdin.

    On the kart, capital A re-arms after a safety stop (``on_rearm``).
    """

    def __init__(self, env: Any, enabled: bool, on_rearm: Any = None) -> None:
        import threading

        self.stream = env.in_stream
        self.enabled = enabled and env.stdin_is_terminal
        self._event = threading.Event()
        self._done = threading.Event()
        self._saved: Any = None
        self._thread: Any = None
        self._on_rearm = on_rearm

    def pressed(self) -> bool:
        return self._event.is_set()

    def __enter__(self) -> SpaceBar:
        if not self.enabled:
            return self
        import termios
        import threading
        import tty

        fd = self.stream.fileno()
        try:
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
        except termios.error:
            self.enabled = False
            return self
        self._thread = threading.Thread(target=self._read, args=(fd,), name="space-bar", daemon=True)
        self._thread.start()
        return self

    def _read(self, fd: int) -> None:
        import os
        import select

        while not self._done.is_set():
            ready, _, _ = select.select([fd], [], [], 0.05)
            if ready:
                try:
                    key = os.read(fd, 1)
                except OSError:
                    return
                if key in (b" ", b"q", b"Q"):
                    self._event.set()
                    return
                if key == b"A" and self._on_rearm is not None:
                    self._on_rearm()

    def __exit__(self, *exc: object) -> None:
        if not self.enabled:
            return
        import termios

        self._done.set()
        if self._thread is not None:
            self._thread.join(0.5)
        if self._saved is not None:
            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)


class LiveView:
    """The live rich view on stderr (terminal only): mode, lap and sector times, speed, steer, ages, warnings."""

    def __init__(self, env, mode: str, backend: str, enabled: bool, corrections: Any = None) -> None:
        self.env, self.mode, self.backend, self.enabled = env, mode, backend, enabled
        self.corrections = corrections  # gnss.corrections.Corrections with --ntrip: its counters get rows
        self.ntrip_note = "-"  # the caster's last drop or reconnect (set by the drive's status hook)
        self._live: Any = None
        self._last = 0.0

    def __enter__(self) -> LiveView:
        if self.enabled:
            from rich.live import Live

            self._live = Live(console=self.env.console, refresh_per_second=4, transient=True)
            self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.__exit__(None, None, None)

    def update(self, st: dict) -> None:
        import time

        if self._live is None or time.monotonic() - self._last < 0.25:
            return
        self._last = time.monotonic()
        from rich.table import Table

        tb = Table(show_header=False, title=f"av4ev drive {self.mode} -- {self.backend} (space or Ctrl-C stops)")
        laps = ", ".join(f"{v:.2f}" for v in st["lap_times_s"]) or "-"
        tb.add_row("time", f"{st['t_s']:.1f} s   lap {min(st['lap'], st['laps'])}/{st['laps']}   laps {laps} s")
        tb.add_row("sectors", " / ".join(f"{v:.2f}" for v in st["sectors_s"]) or "-")
        tb.add_row("speed", f"{st['speed_mps']:.2f} m/s (cmd {st['cmd_speed_mps']:.2f})   steer {st['steer_deg']:+.1f} deg")
        tb.add_row("sensor ages", "  ".join(f"{k} {v * 1e3:.0f} ms" for k, v in st["ages_s"].items()))
        tb.add_row("loop", f"{st['latency_ms']:.2f} ms   XTE {st['xte_m']:.2f} m   off-track {st['off_track']}")
        if self.corrections is not None:
            for k, v in self.corrections.rows():
                tb.add_row(k, v)
            tb.add_row("NTRIP", self.ntrip_note)
        warn = "STOPPED: " + ", ".join(st["causes"]) if st["stopped"] else "-"
        if "disarmed" in st["causes"]:
            warn += " -- press A (shift-a) to arm again"
        tb.add_row("warnings", f"[red]{warn}[/red]" if st["stopped"] else warn)
        self._live.update(tb)


def parse_host_port(text: str, where: str) -> tuple[str, int]:
    """``[HOST:]PORT`` -> (host, port); the host defaults to 127.0.0.1, port 0 picks a free one."""
    from av4ev_cli.netaddr import parse_host_port as parse

    return parse(text, None, where, default_host="127.0.0.1", min_port=0)


def veh_path(env, vehicle: str) -> Path | None:
    try:
        return env.search("calibrations").resolve(vehicle, "vehicle file")
    except InputError:
        return None


def _print_summary(env, s: dict) -> None:
    from rich.table import Table

    table = Table(show_header=False, title=f"drive {s['mode']} ({s['backend']}), ended: {s['ended']}")
    laps = ", ".join(f"{v:.2f}" for v in s["lap_times_s"]) or "-"
    rows = [
        ("laps", f"{s['laps_completed']}: {laps} s (race line profile {s['raceline_lap_time_s']:.2f} s)"),
        ("sectors", "; ".join(" / ".join(f"{v:.2f}" for v in lap) for lap in s["sector_times_s"]) or "-"),
        ("off-track events", str(s["off_track_events"])),
        ("cross-track error", f"RMS {s['rms_cross_track_error_m']} m, max {s['max_cross_track_error_m']} m"),
        ("stops", ", ".join(f"{x['reason']} at {x['t_s']:.2f} s" for x in s["stops"]) or "none"),
        ("speed", f"{s['sim_speed_factor']}x real time, loop p99 {s['loop_latency_p99_ms']} ms"),
        ("log", s["log_path"]),
    ]
    for k, v in rows:
        table.add_row(k, v)
    env.console.print(table)
