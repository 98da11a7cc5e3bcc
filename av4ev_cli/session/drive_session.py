"""A drive session: everything a run of :func:`av4ev_cli.drive.loop.run` needs, built from a
:class:`~av4ev_cli.session.drive_request.DriveRequest`, with no terminal.

    files = open_drive_files(request, search, operator)        # inputs, checked
    log_path = ...                                             # the caller's rule (drive: runs/<UTC>-<mode>.mcap)
    with build_drive_session(request, files, log_path, operator) as session:
        result = session.run()                                 # (the kart: session.arm() first)
    summary = session.summary(result)

The builder prepares the race line, the backend (the simulator, a replay of a ``--log-raw`` log, or the kart
after its preflight), and opens the run log with its metadata and attachments. Closing the session closes
the backend, stops the corrections and closes the log, in that order.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.drive_setup import DriveSetup
from av4ev_cli.drive.loop import RunResult
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.drive.safety import watched_sensors
from av4ev_cli.log.channel_schemas import NTRIP_TOPIC
from av4ev_cli.session.drive_files import DriveFiles, attachments, geodetic, run_metadata
from av4ev_cli.session.drive_request import DriveRequest, Operator

if TYPE_CHECKING:
    from av4ev_cli.log.run_log import RunLog
    from av4ev_cli.session.kart_session import KartParts

Status = Callable[[dict[str, Any]], None]


@dataclass
class DriveSession:
    """A run ready to go: its setup, backend and open log (and on the kart its corrections and preflight)."""

    request: DriveRequest
    files: DriveFiles
    setup: DriveSetup
    backend: Backend
    log: RunLog | None  # None: a headless run (a campaign's) keeps no log
    log_path: Path | None
    raceline_source: str  # the summary's raceline_source: "csv", "track" or "optimised"
    geo: Callable[[float, float], tuple[float, float, float]] | None
    kart: KartParts | None = None
    preflight: dict[str, Any] = field(default_factory=dict)

    @property
    def corrections(self) -> Any:
        return None if self.kart is None else self.kart.corrections

    @property
    def arm(self) -> Callable[[], None] | None:
        """Arming the kart (the operator's ARM, the A key after a safety stop); None off the kart."""
        return None if self.kart is None else self.kart.backend.arm

    def run(self, should_stop: Callable[[], bool] | None = None, status: Status | None = None,
            ntrip_note: Callable[[str], None] | None = None) -> RunResult:
        """Drive (:func:`av4ev_cli.drive.loop.run`); the caster's drops go into the log and to ``ntrip_note``."""
        from av4ev_cli.drive.loop import run

        return run(self.setup, self.backend, self.log, self.geo, should_stop=should_stop,
                   status=self._status(status, ntrip_note))

    def _status(self, status: Status | None, ntrip_note: Callable[[str], None] | None) -> Status:
        corrections, log = self.corrections, self.log

        def on_status(st: dict[str, Any]) -> None:
            if corrections is not None:  # the caster's drops and reconnects: in the log, and said
                for event in corrections.events():
                    if log is not None:
                        log.record(NTRIP_TOPIC, st["t_s"], {"kind": event.kind, "message": event.message})
                    if ntrip_note is not None:
                        ntrip_note(event.message)
            if status is not None:
                status(st)

        return on_status

    def close(self) -> None:
        """The loop has sent its stops: close the backend's links, stop the corrections, close the log."""
        try:
            self.backend.close()
        finally:
            try:
                if self.corrections is not None:
                    self.corrections.stop()
            finally:
                if self.log is not None:
                    self.log.close()

    def __enter__(self) -> DriveSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def summary(self, result: RunResult, plot: Path | None = None) -> dict[str, Any]:
        """The run's summary with the session's part (preflight, ntrip, race line source, seed, log; the plot
        written to ``plot``). Call it after :meth:`close` (the corrections' report is final then)."""
        summary = result.summary
        if self.kart is not None:
            kart, verdict = self.request.kart, self.preflight
            assert kart is not None
            summary["preflight"] = {"ok": verdict.get("ok"), "failed": verdict.get("failed", []),
                                    "skipped_failures": kart.skip_preflight and not verdict.get("ok", True)}
        if self.corrections is not None:
            summary["ntrip"] = self.corrections.report()
        summary["raceline_source"] = self.raceline_source
        summary["seed"] = self.request.seed
        summary["log_path"] = None if self.log_path is None else str(self.log_path)
        if self.request.log_ros2 is not None:
            summary["log_ros2_path"] = str(self.request.log_ros2)
        if plot is not None:
            from av4ev_cli.drive.run_plot import plot_run

            plot_run(result, self.files.track, self.setup.raceline, plot)
            summary["plot"] = str(plot)
        return summary


def _backend(request: DriveRequest, files: DriveFiles, line: RaceLine, log_dir: Path,
             operator: Operator) -> tuple[Backend, Any, KartParts | None]:
    """(backend, perception pipeline or None, the kart's parts on the kart)."""
    cfg, cal = files.cfg, files.calibration
    if request.backend == "kart":
        from av4ev_cli.session.kart_session import open_kart

        kart = open_kart(request, files, line, log_dir, operator)
        return kart.backend, kart.perception, kart
    if request.backend == "replay":
        from av4ev_cli.drive.replay import ReplayBackend, frame_size
        from av4ev_cli.perception.pipeline import Perception

        assert files.replay is not None
        width, height = frame_size(files.replay) or (cfg.camera.width_px, cfg.camera.height_px)
        perception = Perception(cal, width, height) if request.mode == "reactive" else None
        return ReplayBackend(files.replay.samples), perception, None
    from av4ev_cli.sim.sim_backend import make_sim_backend

    backend, perception = make_sim_backend(request.mode, files.track, line, files.vehicle, cal, cfg, request.seed,
                                           files.faults)
    return backend, perception, None


def _kart_metadata(kart: KartParts, skip_preflight: bool) -> dict[str, str]:
    verdict = kart.preflight
    return {"preflight_json": json.dumps(verdict), "skip_preflight": str(skip_preflight).lower(),
            "preflight_failed": ",".join(verdict.get("failed", [])),
            "kill_switch_tested": str(verdict.get("kill_switch_tested", False)).lower(),
            "ntrip": "" if kart.corrections is None else kart.corrections.label}


def build_drive_session(request: DriveRequest, files: DriveFiles, log_path: Path | None, operator: Operator,
                        prepared_line: tuple[RaceLine, str] | None = None) -> DriveSession:
    """The race line, the backend (on the kart: corrections and preflight first) and the open run log
    (``log_path`` None: no log, a headless simulator run; not on the kart). ``prepared_line``: the race
    line and its source already prepared for these files (a campaign's, once per track), else it is prepared here."""
    from av4ev_cli.drive.race_line import race_line_for

    if log_path is None and request.backend == "kart":
        raise ValueError("a run on the kart always keeps its log")
    if prepared_line is None:
        with operator.busy("preparing the race line..."), operator.named("race line"):
            prepared_line = race_line_for(files.track, files.vehicle, request.raceline, files.cap_mps)
    line, source = prepared_line
    logged = log_path is not None  # a headless run reads no file again for a log
    meta = run_metadata(request, files, source) if logged else {}
    files_used = attachments(request, files) if logged else []
    geo = geodetic(files.track)
    backend, perception, kart = _backend(request, files, line, Path.cwd() if log_path is None else log_path.parent,
                                         operator)
    setup = DriveSetup(request.mode, files.track, line, files.vehicle, files.cfg, laps=request.laps,
                       duration_s=request.duration_s, max_speed_mps=files.cap_mps, perception=perception,
                       realtime=request.realtime, log_raw=request.log_raw)
    if log_path is None:
        return DriveSession(request, files, setup, backend, None, None, source, geo)
    if kart is not None:
        assert request.kart is not None
        meta.update(_kart_metadata(kart, request.kart.skip_preflight))
    try:
        from av4ev_cli.log.run_log import RunLog

        log = RunLog(log_path, meta, files_used, image_hz=files.cfg.log.image_hz, raw=request.log_raw,
                     extra_topics=() if kart is None or kart.corrections is None else (NTRIP_TOPIC,),
                     sensors=watched_sensors(request.mode, backend.needs), ros2=request.log_ros2)
    except BaseException:  # no log, no run: close the kart's links and the corrections
        if kart is None:
            backend.close()
        else:
            from av4ev_cli.session.kart_session import close_kart

            close_kart(kart.backend, kart.corrections)
        raise
    return DriveSession(request, files, setup, backend, log, log_path, source, geo, kart,
                        {} if kart is None else kart.preflight)
