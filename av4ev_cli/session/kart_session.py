"""``--backend kart``: the corrections, ``av4ev preflight``'s checks before anything is armed, the kart's
devices (:class:`av4ev_cli.drive.kart_backend.KartBackend`) and perception at the camera's frame size.

Nothing but neutral goes to the MCS here; arming is the operator's (after the run log is open). On any
failure what was opened is closed again (the corrections stopped, the kart's links closed).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from av4ev_cli.drive.kart_backend import KartBackend
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.errors import WorkFailed
from av4ev_cli.session.drive_files import DriveFiles
from av4ev_cli.session.drive_request import DriveRequest, KartRequest, Operator


@dataclass
class KartParts:
    """The opened kart: its backend, the perception pipeline (reactive), the started corrections (``--ntrip``)
    and the preflight verdict (``preflight_json`` in the log)."""

    backend: KartBackend
    perception: Any
    corrections: Any
    preflight: dict[str, Any]


def close_kart(backend: KartBackend | None, corrections: Any) -> None:
    """Close the kart's links (nothing was armed, or the loop has sent its stops) and stop the corrections."""
    try:
        if backend is not None:
            backend.close()
    finally:
        if corrections is not None:
            corrections.stop()


def check_before_arming(request: DriveRequest, files: DriveFiles, line: RaceLine, log_dir: Path, corrections: Any,
                        operator: Operator) -> dict[str, Any]:
    """``av4ev preflight``'s checks on the devices the drive will use, before anything is armed.

    A FAIL refuses to go on (WorkFailed, exit 1: nothing was sent but neutral) unless ``skip_preflight``;
    returns the verdict (with the operator's kill-switch answer) for the log.
    """
    from av4ev_cli.preflight import PreflightConfig, run_preflight

    kart = request.kart
    assert kart is not None
    answer = operator.kill_switch_answer(kart.kill_switch_tested)
    track, vehicle, cal, cfg = files.track, files.vehicle, files.calibration, files.cfg
    loaders = {"track": lambda: track, "vehicle": lambda: vehicle, "calibration": lambda: cal,
               "drive config": lambda: cfg}
    pcfg = PreflightConfig(mode=request.mode, duration_s=kart.preflight_duration_s, kill_switch_tested=answer != "no",
                           track=track, raceline=line, vehicle=vehicle, calibration=cal,
                           geofence_margin_m=cfg.safety.geofence_margin_m, files=loaders, log_dir=log_dir,
                           corrections=corrections, **kart.devices())
    operator.preflight_started(kart.preflight_duration_s)
    with operator.named("preflight"):
        result = run_preflight(pcfg)
    verdict = {**result.as_json(), "kill_switch_tested": answer != "no", "kill_switch_answer": answer,
               "config": str(request.config) if request.config is not None else None}
    operator.preflight_done(result)
    if not result.ok:
        failed = ", ".join(result.as_json()["failed"])
        if not kart.skip_preflight:
            raise WorkFailed(f"preflight failed ({failed}): not armed, nothing but neutral was sent to the kart; fix "
                             "them (the table above says how), or give --skip-preflight to drive anyway")
        operator.warn(f"preflight failed ({failed}); --skip-preflight: driving anyway, and the log says so")
    return verdict


def _backend(request: DriveRequest, kart: KartRequest, files: DriveFiles, corrections: Any,
             operator: Operator) -> KartBackend:
    """The MCS link, the camera (reactive) or the pose sensors (pursuit: GNSS, heading, IMU)."""
    from av4ev_cli.drive.kart_pose import PoseConfig

    pose = None
    if request.mode == "pursuit":
        track = files.track
        assert track.origin is not None
        pose = PoseConfig(track.origin, track.projection, files.vehicle.gnss.heading_offset_deg,
                          gnss_port=kart.gnss_port, gnss_baud=kart.gnss_baud, gpsd=kart.gpsd, imu_port=kart.imu_port,
                          corrections=corrections)
    with operator.named("kart"):
        return KartBackend(kart.mcs_port, kart.camera, auto_rearm=kart.auto_rearm, pose=pose)


def _perception(request: DriveRequest, files: DriveFiles, backend: KartBackend) -> Any:
    """Reactive: the pipeline at the camera's frame size (the config's ``camera`` size when it does not say)."""
    if request.mode != "reactive":
        return None
    from av4ev_cli.perception.pipeline import Perception

    cam = backend.camera
    assert cam is not None
    return Perception(files.calibration, cam.width or files.cfg.camera.width_px,
                      cam.height or files.cfg.camera.height_px)


def _start_corrections(kart: KartRequest, operator: Operator) -> Any:
    """``--ntrip``: the corrections flow from now to the end of the run (None without)."""
    if kart.corrections is None:
        return None
    from av4ev_cli.gnss.corrections import Corrections

    corrections = Corrections(kart.corrections)
    with operator.named("corrections"):
        corrections.start()
    return corrections


def open_kart(request: DriveRequest, files: DriveFiles, line: RaceLine, log_dir: Path,
              operator: Operator) -> KartParts:
    """Corrections, preflight, then the devices: everything of the kart but arming."""
    kart = request.kart
    assert kart is not None
    if request.mode == "pursuit":
        files.track.require_origin("pursuit on the kart (GNSS fixes to the track's frame)")
    corrections = _start_corrections(kart, operator)
    try:
        preflight = check_before_arming(request, files, line, log_dir, corrections, operator)
        backend = _backend(request, kart, files, corrections, operator)
    except BaseException:
        if corrections is not None:
            corrections.stop()
        raise
    try:
        perception = _perception(request, files, backend)
    except BaseException:
        close_kart(backend, corrections)
        raise
    return KartParts(backend, perception, corrections, preflight)
