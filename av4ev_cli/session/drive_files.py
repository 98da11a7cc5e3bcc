"""The files a drive reads, opened and checked before any output is chosen; and what of them goes into the
run's log (its ``av4ev`` metadata record and the attachments) and the GNSS fixes' latitude/longitude.

Order (so that the first bad input is the one named): the ``--sim-fault`` specs, the replayed log, the
drive config (a replay's own when none is given), the track, the vehicle, the calibration.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import cast

from av4ev_cli.drive.drive_config import DriveConfig, load_drive_config
from av4ev_cli.drive.replay import RawLog
from av4ev_cli.drive.samples import Sample
from av4ev_cli.errors import InputError
from av4ev_cli.perception.calibration import BevCalibration
from av4ev_cli.resources import Kind, SearchPath
from av4ev_cli.session.drive_request import DriveRequest, Operator
from av4ev_cli.sim.faults import Faults
from av4ev_cli.track import Track
from av4ev_cli.vehicle import Vehicle

ATTACH_MAX_BYTES = 64 * 1024 * 1024  # every file the run used goes into its log; none is near this
Search = Callable[[Kind], SearchPath]  # where to look for tracks and calibrations (cli.env.Environment.search)


@dataclass
class DriveFiles:
    """What the run reads: the loaded files and their paths, the config, a replay's samples, the speed cap."""

    track: Track
    vehicle: Vehicle
    vehicle_path: Path | None  # None: a vehicle that is no file of its own (the search did not find one)
    calibration: BevCalibration
    calibration_path: Path
    cfg: DriveConfig
    cap_mps: float  # the hard speed cap: the request's, else the config's, else the vehicle's
    faults: Faults
    replay: RawLog | None = None

    @property
    def replay_samples(self) -> list[tuple[float, Sample]] | None:
        return None if self.replay is None else self.replay.samples

    def inputs(self, request: DriveRequest) -> list[Path | None]:
        """Every file the run reads (an output must be none of them)."""
        return [self.track.path, request.raceline, request.config, self.calibration_path, request.replay_input,
                self.vehicle_path]


def _vehicle_path(search: Search, vehicle: str) -> Path | None:
    try:
        return search("calibrations").resolve(vehicle, "vehicle file")
    except InputError:
        return None


def _config(request: DriveRequest, replay: RawLog | None) -> DriveConfig:
    """``--config``, else the config a replayed log was recorded with (migrated), else the defaults."""
    if replay is None or request.config is not None:
        return load_drive_config(request.config)
    from av4ev_cli.drive.replay import recorded_config

    return recorded_config(replay.meta) or load_drive_config(None)


def open_drive_files(request: DriveRequest, search: Search, operator: Operator,
                     config: DriveConfig | None = None, track: Track | None = None) -> DriveFiles:
    """Every input of ``request`` opened and validated (InputError, one line, on the first bad one);
    ``config``: the drive config itself (a campaign's, its varied values set) instead of ``request.config``'s;
    ``track``: ``request.track`` already loaded (a campaign loads each once)."""
    from av4ev_cli.perception.calibration import load_calibration
    from av4ev_cli.resources import open_track, open_vehicle
    from av4ev_cli.sim.faults import parse_fault

    with operator.named("files"):
        faults = Faults(tuple(parse_fault(spec) for spec in request.sim_faults))
    replay = None
    if track is None:  # first: a ROS 2 recording's fixes need its origin
        track = open_track(request.track, search("tracks"))
    if request.backend == "replay":
        from av4ev_cli.drive.replay import check_replay_mode, load_raw_log

        assert request.replay_input is not None
        replay = load_raw_log(request.replay_input, track.origin, dict(request.replay_topics))
        check_replay_mode(replay, request.mode)
        if replay.warning:
            operator.warn(replay.warning)  # a log cut short replays up to the cut
    cfg = _config(request, replay) if config is None else config
    vehicle = open_vehicle(request.vehicle, search("calibrations"))
    calibration_path = search("calibrations").resolve(request.calibration, "calibration")
    calibration = load_calibration(calibration_path)
    cap_mps = speed_cap_mps(request.max_speed_mps, cfg, vehicle)
    return DriveFiles(track, vehicle, _vehicle_path(search, request.vehicle), calibration, calibration_path, cfg,
                      cap_mps, faults, replay)


def speed_cap_mps(asked_mps: float | None, cfg: DriveConfig, vehicle: Vehicle) -> float:
    """The hard speed cap (m/s): the request's (``--max-speed``), else the config's, else the vehicle's; the least."""
    return min(v for v in (asked_mps, cfg.max_speed_mps, vehicle.max_speed_mps) if v is not None)


def run_metadata(request: DriveRequest, files: DriveFiles, raceline_source: str) -> dict[str, str]:
    """The log's ``av4ev`` metadata record (docs/drive.md); the kart's preflight is added later."""
    import av4ev_cli

    meta = {"av4ev_version": av4ev_cli.__version__, "seed": str(request.seed), "mode": request.mode,
            "backend": request.backend, "track": files.track.name, "raceline_source": raceline_source,
            "vehicle": files.vehicle.name, "calibration": files.calibration.name, "max_speed_mps": str(files.cap_mps),
            "laps": str(request.laps), "duration_s": str(request.duration_s),
            "sim_faults": ",".join(request.sim_faults), "config_json": json.dumps(files.cfg.model_dump())}
    if request.replay_input is not None:
        meta["replay_of"] = str(request.replay_input)
    return meta


def attachments(request: DriveRequest, files: DriveFiles) -> list[tuple[str, str, bytes]]:
    """(name, media type, bytes) of the track, vehicle, calibration, config and race line files the run used."""
    from av4ev_cli.files import read_input_bytes

    out = [(f"{kind}/{path.name}", "application/yaml", read_input_bytes(path, "an input file", ATTACH_MAX_BYTES))
           for kind, path in (("track", files.track.path), ("vehicle", files.vehicle_path),
                              ("calibration", files.calibration_path), ("config", request.config))
           if path is not None and Path(path).is_file()]
    if request.raceline is not None:
        out.append((f"raceline/{Path(request.raceline).name}", "text/csv",
                    read_input_bytes(request.raceline, "a race line CSV", ATTACH_MAX_BYTES)))
    return out


def geodetic(track: Track) -> Callable[[float, float], tuple[float, float, float]] | None:
    """Local (x_m, y_m) to (latitude deg, longitude deg, altitude m) for the log's fixes; None without an origin."""
    if track.origin is None:
        return None
    from av4ev_cli.geo import Projection, local_to_geodetic

    origin, projection = track.origin, cast(Projection, track.projection)  # checked when the track was read

    def geo(x_m: float, y_m: float) -> tuple[float, float, float]:
        lat, lon, alt = local_to_geodetic(x_m, y_m, 1.0, origin, projection)
        return float(lat), float(lon), float(alt)

    return geo

