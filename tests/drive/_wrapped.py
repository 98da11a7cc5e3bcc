"""A sim backend wrapped for tests: every Backend call goes to the inner SimBackend; subclasses watch or spoil."""

from __future__ import annotations

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.samples import Sample
from av4ev_cli.sim.kinematic_kart import KartState
from av4ev_cli.sim.sim_backend import SimBackend


class WrappedSim(Backend):
    name = "sim"
    has_ground_truth = True
    needs: tuple[str, ...] = ()
    end_s: float | None = None

    def __init__(self, inner: SimBackend) -> None:
        self.inner, self.cfg = inner, inner.cfg
        self.armed = True

    def advance(self, t_s: float) -> list[Sample]:
        return self.inner.advance(t_s)

    def send(self, steer_deg: float, speed_mps: float) -> None:
        self.inner.send(steer_deg, speed_mps)

    def stop(self, steer_deg: float) -> None:
        self.send(steer_deg, 0.0)  # through send, so that a subclass that records sends sees the stops

    def disarm(self) -> None:
        pass

    def truth(self) -> KartState:
        return self.inner.truth()

    def close(self) -> None:
        self.inner.close()
