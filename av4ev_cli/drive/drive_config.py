"""The drive config (YAML, ``configs/drive.yaml`` documents it): every parameter of the loop with its default.

Read through :func:`av4ev_cli.config.load_model`; unknown keys are refused, and a key that has moved (``sim.camera_fps``
is ``camera.rate_hz`` now) is refused in one line naming its new place. Defaults are the issue's
(the paper's values with its errata fixed). Command-line options override single values with
:meth:`DriveConfig.with_overrides`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, Field, model_validator

from av4ev_cli.config import load_model, validate
from av4ev_cli.perception.scan import N_RAYS
from av4ev_cli.schema import Finite, NonNeg, Positive, Strict

PosInt = Annotated[int, Field(strict=True, gt=0, le=1_000_000)]
RateHz = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.1, le=1000.0)]  # a loop or sensor rate
Seconds = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=60.0)]  # an age, a hold, a step


def _within_the_scan(rays: int) -> int:
    if rays > N_RAYS:
        raise ValueError(f"must be <= {N_RAYS}, the rays of a scan (no gap is ever that wide: the kart would "
                         f"never move), got {rays}")
    return rays


class EkfConfig(Strict):
    """EKF [x, y, yaw]: process noise per step of ``dt0_s`` (scaled by dt / dt0_s) and the 99 % gates."""

    q_diag: tuple[NonNeg, NonNeg, NonNeg] = (0.1, 0.1, 0.1)  # m^2, m^2, rad^2 per dt0_s
    dt0_s: Seconds = 0.02
    p0_diag: tuple[Positive, Positive, Positive] = (1.0, 1.0, 0.1)  # initial covariance
    gnss_sigma_fixed_m: Positive = 0.02  # per axis, RTK fixed
    gnss_sigma_float_m: Positive = 0.2
    gnss_sigma_other_m: Positive = 1.5  # any other fix quality
    heading_sigma_rad: Positive = 0.02
    gate_position: Positive = 9.21  # chi^2, 2 dof, 99 %
    gate_heading: Positive = 6.63  # chi^2, 1 dof, 99 %
    reset_after_rejects: PosInt = 20  # this many position rejects in a row: re-initialise on the fix


class PursuitConfig(Strict):
    """Adaptive pure pursuit: lookahead L = lmin + (v / vmax)(lmax - lmin), clipped."""

    rate_hz: RateHz = 50.0
    lmin_m: Positive = 2.0
    lmax_m: Positive = 5.0
    vmax_mps: Positive = 5.0
    kp: Finite = 2.0
    kd: Finite = 0.02  # s: the paper's Kd = 1.0 per 50 Hz tick of gamma (docs/drive.md)
    dgamma_filter_s: NonNeg = 0.1  # first-order low-pass on d(gamma)/dt (0: raw difference)
    search_m: Positive = 30.0  # forward search window from the last index


class FtgConfig(Strict):
    """Follow-the-gap on the 361-ray scan; v = vmax - (|delta| / deltamax)(vmax - vmin), clipped."""

    eps_m: Positive = 2.5
    vmin_mps: Positive = 2.0
    vmax_mps: Positive = 5.0
    deltamax_rad: Positive = 1.0
    min_gap_rays: Annotated[PosInt, AfterValidator(_within_the_scan)] = 1


class SafetyConfig(Strict):
    """Watchdog ages (s), deadlines, resume time, geofence margin, stop repeats on exit."""

    gnss_max_age_s: Seconds = 0.5
    camera_max_age_s: Seconds = 0.3
    mcs_max_age_s: Seconds = 0.5
    heading_max_age_s: Seconds = 0.5  # the kart's IMU / dual-antenna heading (pursuit on --backend kart)
    missed_deadlines: PosInt = 5
    resume_after_s: Seconds = 1.0
    geofence_margin_m: NonNeg = 1.0
    stop_repeats: Annotated[int, Field(strict=True, gt=0, le=100)] = 5


class CameraConfig(Strict):
    """The camera, on every backend: its frame rate is the reactive loop's rate (a tick per frame), its size
    what the simulator renders and what the kart's frames are taken to be when the capture does not say."""

    rate_hz: RateHz = 30.0
    width_px: Annotated[int, Field(strict=True, gt=0, le=8192)] = 640
    height_px: Annotated[int, Field(strict=True, gt=0, le=8192)] = 360


class LogConfig(Strict):
    """What the run's MCAP log keeps beyond every message."""

    image_hz: RateHz = 2.0  # decimated CompressedImage rate (every frame with --log-raw)


class SimConfig(Strict):
    """The simulator's sensor models and start (estimates, marked so)."""

    gnss_rate_hz: RateHz = 10.0
    gnss_sigma_m: NonNeg = 0.02  # RTK fixed, per axis
    gnss_float_sigma_m: NonNeg = 0.15
    imu_rate_hz: RateHz = 100.0
    imu_yaw_sigma_rad: NonNeg = 0.005
    imu_rate_sigma_radps: NonNeg = 0.01
    imu_rate_bias_radps: Finite = 0.002
    wheel_sigma_mps: NonNeg = 0.03
    mcs_rate_hz: RateHz = 20.0
    camera_noise_sigma: NonNeg = 3.0
    camera_latency_s: NonNeg = 0.05  # frames reach the loop this long after capture (stamped at capture)
    start_offset_m: Finite = 1.0  # start this far past the start/finish line along the race line


# keys that have left ``sim``: a config naming one is refused with the new place; an old log's is migrated
MOVED_TO_CONFIG = {"camera_fps": ("camera", "rate_hz"), "camera_width_px": ("camera", "width_px"),
                   "camera_height_px": ("camera", "height_px"), "image_log_hz": ("log", "image_hz")}
MOVED_TO_VEHICLE = ("rear_overhang_m",)  # the kart's footprint: the vehicle file, under the same name


def _moved(key: str) -> str | None:
    """Where ``sim.<key>`` is now, in words for the one-line refusal; None if it has not moved."""
    if key in MOVED_TO_CONFIG:
        section, field = MOVED_TO_CONFIG[key]
        return f"sim.{key} has moved: use {section}.{field} (docs/drive.md)"
    if key in MOVED_TO_VEHICLE:
        return f"sim.{key} has moved to the vehicle file: use {key} there (docs/files.md)"
    return None


class DriveConfig(Strict):
    """The whole drive config."""

    max_speed_mps: Positive | None = None  # hard cap applied last (None: the vehicle's)
    ekf: EkfConfig = EkfConfig()
    pursuit: PursuitConfig = PursuitConfig()
    ftg: FtgConfig = FtgConfig()
    safety: SafetyConfig = SafetyConfig()
    camera: CameraConfig = CameraConfig()
    log: LogConfig = LogConfig()
    sim: SimConfig = SimConfig()

    @model_validator(mode="before")
    @classmethod
    def _refuse_moved_keys(cls, data: Any) -> Any:
        """One line naming the new place of a key that has moved (docs/drive.md, Config)."""
        sim = data.get("sim") if isinstance(data, dict) else None
        for key in sim if isinstance(sim, dict) else ():
            moved = _moved(key) if isinstance(key, str) else None
            if moved is not None:
                raise ValueError(moved)
        return data

    @model_validator(mode="after")
    def _frames_can_be_fresh(self) -> DriveConfig:
        """A simulated frame older than the watchdog's limit when it arrives would hold the kart for good."""
        latency_s, max_age_s = self.sim.camera_latency_s, self.safety.camera_max_age_s
        if latency_s >= max_age_s:
            raise ValueError(f"sim.camera_latency_s: must be < safety.camera_max_age_s ({max_age_s:g} s: every frame "
                             f"would arrive stale and the kart would never move), got {latency_s:g}")
        return self

    def with_overrides(self, values: dict[str, Any], where: str = "config") -> DriveConfig:
        """A copy with dotted keys set (``{"pursuit.kp": 1.5}``), validated again."""
        data = self.model_dump()
        for key, value in values.items():
            node = data
            parts = key.split(".")
            for p in parts[:-1]:
                node = node.setdefault(p, {})
            node[parts[-1]] = value
        return validate(DriveConfig, data, where)


def migrate_recorded(data: Any) -> Any:
    """A config as an older log recorded it (``config_json``), with the moved keys put where they are now.

    ``sim.rear_overhang_m`` is dropped: the footprint is the vehicle file's now (the same 0.35 m by default).
    """
    if not isinstance(data, dict) or not isinstance(data.get("sim"), dict):
        return data
    sim = dict(data["sim"])
    data = {**data, "sim": sim}
    for key in MOVED_TO_VEHICLE:
        sim.pop(key, None)
    for key, (section, field) in MOVED_TO_CONFIG.items():
        if key in sim:
            data[section] = {**data.get(section, {}), field: sim.pop(key)}
    return data


def load_drive_config(path: Path | None) -> DriveConfig:
    """The config file at ``path`` (validated), or the defaults."""
    return DriveConfig() if path is None else load_model(DriveConfig, Path(path))
