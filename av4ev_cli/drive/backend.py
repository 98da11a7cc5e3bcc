"""The one interface between the driving loop and what it drives: the simulator, the real kart, a replay.

:class:`Backend` is a :class:`typing.Protocol`: :class:`av4ev_cli.sim.sim_backend.SimBackend`,
:class:`av4ev_cli.drive.kart_backend.KartBackend` and :class:`av4ev_cli.drive.replay.ReplayBackend`
implement it and mypy checks them against it. The loop asks nothing else of a backend: what a
backend can do beyond the common part is declared here (``has_ground_truth``, ``needs``,
``end_s``), never probed.
"""

from __future__ import annotations

from typing import Protocol

from av4ev_cli.drive.samples import GroundTruth, Sample


class Backend(Protocol):
    """What the loop calls, once a tick: ``advance`` to the tick's time, then ``send`` one command."""

    name: str  # "sim", "kart", "replay": the summary's and the log's word for it
    has_ground_truth: bool  # truth() gives the true pose (the simulator); else the metrics use the EKF pose
    needs: tuple[str, ...]  # inputs the watchdog must also see fresh beyond the mode's (the kart's "heading")
    end_s: float | None  # the time its data ends (a replay), None: open-ended
    armed: bool  # False while only stops may go out (the kart after a safety stop, until the operator re-arms)

    def advance(self, t_s: float) -> list[Sample]:
        """Run (or wait) to loop time ``t_s`` (s); the samples that arrived since the last call, in time order."""
        ...

    def send(self, steer_deg: float, speed_mps: float) -> None:
        """One command: steering-shaft angle (deg, positive left) and desired speed (m/s)."""
        ...

    def stop(self, steer_deg: float) -> None:
        """One stop command: speed 0, the steering held at ``steer_deg`` (sent on every way out of the loop)."""
        ...

    def disarm(self) -> None:
        """After a safety stop: the kart takes only stops until the operator arms again (no-op elsewhere)."""
        ...

    def truth(self) -> GroundTruth | None:
        """The true pose now when ``has_ground_truth``, else None."""
        ...

    def close(self) -> None:
        """Release ports and threads (the loop has sent its stops)."""
        ...
