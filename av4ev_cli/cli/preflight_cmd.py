"""``av4ev preflight``: the go/no-go before the kart moves."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import typer

from av4ev_cli.cli import device_options as devices
from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.ntrip_options import GGA_INTERVAL, NTRIP, NTRIP_VERSION, corrections_config, rtcm_port_option
from av4ev_cli.cli.options import JSON, Mode, as_flags, distinct_devices, positive, run_output, seconds
from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.gnss.settings import MinFix

FLAGS = {"mcs_port": "--mcs-port", "gnss_port": "--gnss-port", "gpsd": "--gpsd", "imu_port": "--imu-port",
         "camera": "--camera", "interface": "--interface", "channel": "--channel", "bitrate": "--bitrate",
         "sample_point": "--sample-point", "mode": "--mode", "duration_s": "--duration", "port": "--gnss-port",
         "baud": "--gnss-baud", "server": "--gpsd"}
COLOURS = {"PASS": "green", "WARN": "yellow", "FAIL": "red", "SKIP": "dim"}


def preflight(
    mode: Mode = typer.Option(Mode.pursuit, "--mode", case_sensitive=False, help="pursuit (needs GNSS + the MCS link) or reactive (needs the "
                             "camera + the MCS link): which devices are required."),
    mcs_port: str = devices.mcs_port("only neutral, steer 0 and speed 0, is sent"),
    gnss_port: str = devices.gnss_port(),
    gnss_baud: int = devices.GNSS_BAUD,
    gpsd_server: str = devices.gpsd(),
    imu_port: str = devices.imu_port(),
    camera: str = devices.camera(),
    interface: str = typer.Option(None, "--interface", help="python-can interface of the CAN adapter (listens only): "
                                  "socketcan, slcan, pcan, virtual, ..."),
    channel: str = typer.Option(None, "--channel", help="python-can channel: can0, /dev/ttyACM0, a pty ..."),
    bitrate: int = typer.Option(50000, "--bitrate", help="Bus bitrate in bit/s (the kart: 50000)."),
    sample_point: float = typer.Option(None, "--sample-point", metavar="PCT", help="Sample point in % for "
                                       "slcan/pcan (the firmware: 60)."),
    track: str = typer.Option("purdue-gp", "--track", help="Track name or YAML file (the kart must be on it)."),
    raceline: Path = typer.Option(None, "--raceline", metavar="CSV", dir_okay=False, help="Race line CSV to check "
                                  "(default: the track's own race line, if it has one)."),
    vehicle: str = devices.VEHICLE,
    calibration: str = typer.Option("oakd-bev", "--calibration", help="BEV calibration name or path."),
    config: Path = typer.Option(None, "--config", dir_okay=False, help="Drive config YAML to check (default: the "
                                "defaults)."),
    min_fix: MinFix = typer.Option(MinFix.RTK_FIXED, "--min-fix", case_sensitive=False,
                                   help="Worst GNSS fix allowed."),
    duration: float = typer.Option(5.0, "--duration", metavar="S", help="Listen to every device for S seconds."),
    kill_switch_tested: bool = devices.kill_switch_tested("otherwise asked at a terminal; without it: FAIL"),
    ntrip_url: str = NTRIP,
    ntrip_version: int = NTRIP_VERSION,
    rtcm_port: str = rtcm_port_option("--gnss-port"),
    gga_interval: float = GGA_INTERVAL,
    log: Path = typer.Option(None, "--log", metavar="FILE.json", dir_okay=False,
                             help="Where the verdict is kept (default: runs/<time>-preflight.json)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --log file."),
    json_out: bool = JSON,
) -> int:
    """Go/no-go before the kart moves: every device, file and the laptop checked at once.

    Listens to the MCS link, the CAN bus, the GNSS receiver, the IMU and the camera together for
    --duration seconds, then prints one table (PASS / WARN / FAIL / SKIP) with what to do for each
    failure. It never moves the kart: nothing is sent on CAN, and only neutral (steer 0, speed 0)
    over the MCS link. Exit 0 when nothing fails, 1 when a check fails.

    Examples:
      av4ev preflight --mcs-port /dev/ttyUSB0 --gnss-port /dev/ttyACM0 --imu-port /dev/ttyUSB1 \\
          --interface socketcan --channel can0
      av4ev preflight --mode reactive --mcs-port /dev/ttyUSB0 --camera 0 --kill-switch-tested --json
      av4ev preflight --mcs-port /dev/ttyUSB0 --gnss-port /dev/ttyACM0 --ntrip ntrip://me@caster.example.org:2101/VRS
    """
    from av4ev_cli.preflight import PreflightConfig

    env = get_env()
    seconds(duration, "--duration", 600.0)
    positive(bitrate, "--bitrate")
    if gnss_port is not None and gpsd_server is not None:
        raise InputError("give one GNSS source: --gnss-port or --gpsd", "preflight")
    if channel is not None and interface is None:
        raise InputError("--channel goes with --interface", "preflight")
    quality = MinFix(min_fix).quality
    distinct_devices([("--mcs-port", mcs_port), ("--gnss-port", gnss_port), ("--imu-port", imu_port),
                      ("--rtcm-port", rtcm_port), ("--camera", camera), ("--channel", channel)],
                     may_share=[("--gnss-port", "--rtcm-port")])
    corr_cfg = corrections_config(ntrip_url, ntrip_version, rtcm_port, gga_interval, receiver_port=gnss_port,
                                  gpsd=gpsd_server, baud=gnss_baud, receiver_flag="--gnss-port", command="preflight")
    log_path = run_output(env.cwd or Path.cwd(), log, "preflight", ".json", force=force,
                          inputs=_input_paths(env, track, vehicle, calibration, config, raceline))
    files = _DriveFiles(env, track, vehicle, calibration, config, raceline)
    t, veh, cfg_drive = files.loaded.get("track"), files.loaded.get("vehicle"), files.loaded.get("config")
    cwd = env.cwd or Path.cwd()
    answer = kill_switch_answer(env, kill_switch_tested, may_ask=not json_out)
    confirmed = answer != "no"
    cfg = PreflightConfig(mode=mode, duration_s=duration, mcs_port=mcs_port, gnss_port=gnss_port, gnss_baud=gnss_baud,
                          gpsd=gpsd_server, imu_port=imu_port, camera=camera, can_interface=interface,
                          can_channel=channel, can_bitrate=bitrate, can_sample_point=sample_point,
                          kill_switch_tested=confirmed, min_fix=quality, track=t, raceline=files.race_line, vehicle=veh,
                          calibration=files.loaded.get("calibration"),
                          geofence_margin_m=cfg_drive.safety.geofence_margin_m if cfg_drive is not None else 1.0,
                          files=files.loaders, log_dir=cwd / "runs")
    if not json_out:
        env.info(f"listening for {duration:g} s ..." + (" (after the first correction)" if corr_cfg else ""))
    res = run_with_corrections(cfg, corr_cfg)
    verdict = {**res.as_json(), "kill_switch_tested": confirmed, "kill_switch_answer": answer, "track": track,
               "log_path": str(log_path)}
    _write_log(log_path, verdict)
    if json_out:
        env.print_json(verdict)
    else:
        print_result(env, res)
        env.info(f"verdict kept in {log_path}")
    return ExitStatus.OK if res.ok else ExitStatus.FAILED


class _DriveFiles:
    """The files the drive will use, each loaded once now (so the GNSS and race-line checks can use them):
    ``loaders`` for the files check (a later call gives the same object or raises the same error),
    ``loaded`` those that loaded, ``race_line`` the one to check (``--raceline``, else the track's)."""

    def __init__(self, env: Environment, track: str, vehicle: str, calibration: str, config: Path | None,
                 raceline: Path | None) -> None:
        from av4ev_cli.drive.drive_config import load_drive_config
        from av4ev_cli.perception.calibration import load_calibration
        from av4ev_cli.resources import open_track, open_vehicle

        self.loaded: dict[str, Any] = {}
        self._failed: dict[str, Exception] = {}
        self.loaders: dict[str, Any] = {
            "track": self._once("track", lambda: open_track(track, env.search("tracks"))),
            "vehicle": self._once("vehicle", lambda: open_vehicle(vehicle, env.search("calibrations"))),
            "calibration": self._once("calibration", lambda: load_calibration(
                env.search("calibrations").resolve(calibration, "calibration"))),
            "drive config": self._once("config", lambda: load_drive_config(config))}
        for load in self.loaders.values():
            with contextlib.suppress(Exception):  # the files check reports it
                load()
        self.race_line: Any = None
        t = self.loaded.get("track")
        if t is not None:
            self.loaders["race line file"] = self._once("raceline", lambda: _race_line(t, raceline))
            with contextlib.suppress(Exception):  # the files check reports it
                self.race_line = self.loaders["race line file"]()
            if raceline is None and t.raceline is None:
                del self.loaders["race line file"]

    def _once(self, name: str, load: Any) -> Any:
        """The loader, run once: later calls give the same object or raise the same error."""
        def run() -> Any:
            if name in self._failed:
                raise self._failed[name]
            if name not in self.loaded:
                try:
                    self.loaded[name] = load()
                except Exception as exc:
                    self._failed[name] = exc
                    raise
            return self.loaded[name]
        return run


def run_with_corrections(cfg: Any, corr_cfg: Any) -> Any:
    """:func:`run_preflight` with the flags named, the NTRIP client (if any) running around it."""
    from av4ev_cli.preflight import run_preflight

    if corr_cfg is None:
        with as_flags(FLAGS):
            return run_preflight(cfg)
    from av4ev_cli.cli import ntrip_options
    from av4ev_cli.gnss.corrections import Corrections

    corr = Corrections(corr_cfg)
    ntrip_options.start(corr)
    try:
        cfg.corrections = corr
        with as_flags(FLAGS):
            return run_preflight(cfg)
    finally:
        corr.stop()


def _input_paths(env: Environment, track: str, vehicle: str, calibration: str, config: Path | None,
                 raceline: Path | None) -> list[Path]:
    """The files the checks read (those that resolve), so the verdict never replaces one of them."""
    out: list[Path] = [p for p in (config, raceline) if p is not None]
    for name, kind, what in ((track, "tracks", "track"), (vehicle, "calibrations", "vehicle file"),
                             (calibration, "calibrations", "calibration")):
        try:
            out.append(env.search(kind).resolve(name, what))  # type: ignore[arg-type]
        except InputError:  # the files check reports it
            continue
    return out


def _write_log(path: Path, verdict: dict[str, Any]) -> None:
    import datetime as dt
    import json

    from av4ev_cli.files import atomic_write_text

    record = {"written_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"), **verdict}
    atomic_write_text(path, json.dumps(record, indent=2) + "\n")


def _race_line(track: Any, path: Path | None) -> Any:
    from av4ev_cli.drive.race_line import RaceLine, read_raceline_csv

    if path is not None:
        return read_raceline_csv(Path(path), track.closed)
    if track.raceline is not None:
        return RaceLine.from_xyv(track.raceline, track.closed, "raceline")
    return None


def kill_switch_answer(env: Environment, flag: bool, may_ask: bool) -> str:
    """How the operator confirmed the kill-switch test: "flag" (--kill-switch-tested), "prompt" (asked at a
    terminal and answered yes) or "no"."""
    if flag:
        return "flag"
    if not may_ask or not env.stdin_is_terminal:
        return "no"
    answer = env.ask("Was the remote kill switch tested today (kart on, pressed, the kart cut)? "
                               "Type yes: ")
    return "prompt" if answer.strip().lower() in ("y", "yes") else "no"


def print_result(env: Environment, res: Any) -> None:
    """The verdict table, then one line per failure or warning with what to do, then GO / NO GO."""
    from rich.table import Table

    from av4ev_cli.cli.literal import cell, markup

    t = Table(header_style="bold", title=f"preflight ({res.mode}, {res.duration_s:g} s)")
    for col in ("check", "value", "limit", "status"):
        t.add_column(col)
    for c in res.checks:
        colour = COLOURS[c.status]
        t.add_row(cell(c.name), cell(c.value), cell(c.limit), f"[{colour}]{c.status}[/{colour}]")
    env.console.print(t)
    for c in res.checks:
        if c.status in ("FAIL", "WARN") and c.hint:
            colour = COLOURS[c.status]
            env.console.print(f"[{colour}]{c.status}[/{colour}] {markup(c.name)}: {markup(c.hint)}", markup=True)
    bad = [c.name for c in res.checks if c.status == "FAIL"]
    env.console.print("[green]GO[/green]: nothing failed" if not bad else
                      f"[red]NO GO[/red]: {len(bad)} check(s) failed", markup=True)
