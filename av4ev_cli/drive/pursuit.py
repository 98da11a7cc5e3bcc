"""Adaptive pure pursuit on a race line (the paper's, errata fixed).

* Lookahead L = lmin + (v / vmax)(lmax - lmin), clipped to [lmin, lmax].
* The lookahead point is the first point of the race line at distance >= L from the rear axle,
  searched forward from the last index (wrapping on a closed line), interpolated on its segment.
* gamma = 2 y / L^2 with y the point's signed lateral offset in the vehicle frame (left +).
* delta = kp * gamma + kd * d(gamma)/dt is the steering-shaft angle (rad), clipped to the
  shaft limit; the MCS takes it in degrees. The road wheels turn delta / steering_ratio.
* The target speed is the race line's profile at the lookahead point, capped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from av4ev_cli.drive.drive_config import PursuitConfig
from av4ev_cli.drive.race_line import RaceLine


@dataclass(frozen=True)
class PursuitOutput:
    """One step: shaft angle (rad), target speed (m/s), lookahead point and index, gamma (1/m)."""

    shaft_rad: float
    speed_mps: float
    lookahead_m: float
    target_xy: tuple[float, float]
    target_index: int
    gamma_1pm: float


@dataclass
class Pursuit:
    """Adaptive pure pursuit over ``line``; call with the pose, speed and time each control tick."""

    line: RaceLine
    cfg: PursuitConfig = field(default_factory=PursuitConfig)
    max_shaft_rad: float = math.radians(55.0)
    speed_cap_mps: float = math.inf
    last_index: int | None = None
    _last_gamma: float | None = None
    _last_t: float = 0.0
    _dgdt: float = 0.0

    def __post_init__(self) -> None:
        ds = self.line.ds_m
        self._window = int(min(self.line.n, max(8, math.ceil(self.cfg.search_m / max(float(ds.mean()), 1e-3)))))
        xy, self._vs = self.line.xy_m, self.line.v_mps.tolist()  # plain floats: read every tick
        self._xs, self._ys = xy[:, 0].tolist(), xy[:, 1].tolist()

    def lookahead_m(self, v_mps: float) -> float:
        c = self.cfg
        frac = min(max(abs(v_mps) / c.vmax_mps, 0.0), 1.0)
        return c.lmin_m + frac * (c.lmax_m - c.lmin_m)

    def _window_from(self, start: int, x_m: float, y_m: float) -> tuple[list[int], list[float], int]:
        """(indices, distances m from (x, y), the nearest in the first half) of the window from ``start``."""
        n, xs, ys = self.line.n, self._xs, self._ys
        stop = start + self._window
        idx = [k % n for k in range(start, stop)] if self.line.closed else [min(k, n - 1) for k in range(start, stop)]
        d = [math.hypot(xs[i] - x_m, ys[i] - y_m) for i in idx]
        half = d[: max(2, len(d) // 2)]
        return idx, d, half.index(min(half))

    def target(self, x_m: float, y_m: float, lookahead: float) -> tuple[int, tuple[float, float]]:
        """(index of the segment end, point (x, y) m) of the lookahead point, searching forward.

        Plain Python over the window (a few dozen points): it runs every tick, where numpy's per-call cost
        is more than the arithmetic."""
        if self.last_index is None:
            self.last_index = self.line.nearest(x_m, y_m)
        idx, d, near = self._window_from(self.last_index, x_m, y_m)
        if d[near] > lookahead + 5.0:  # lost (far off the line): start again from the nearest point
            self.last_index = self.line.nearest(x_m, y_m)
            idx, d, near = self._window_from(self.last_index, x_m, y_m)
        self.last_index = idx[near]
        xs, ys = self._xs, self._ys
        j = next((k for k in range(near, len(d)) if d[k] >= lookahead), None)
        if j is None or j == near:
            j = len(d) - 1 if j is None else j
            return idx[j], (xs[idx[j]], ys[idx[j]])
        ax, ay, bx, by = xs[idx[j - 1]], ys[idx[j - 1]], xs[idx[j]], ys[idx[j]]
        # the point on segment a-b at distance `lookahead` from the kart (circle intersection)
        fx, fy, gx, gy = bx - ax, by - ay, ax - x_m, ay - y_m
        qa, qb, qc = fx * fx + fy * fy, 2.0 * (fx * gx + fy * gy), gx * gx + gy * gy - lookahead**2
        disc = max(qb * qb - 4 * qa * qc, 0.0)
        t = (-qb + math.sqrt(disc)) / (2 * qa) if qa > 0 else 1.0
        t = min(max(t, 0.0), 1.0)
        return idx[j], (ax + t * fx, ay + t * fy)

    def __call__(self, x_m: float, y_m: float, yaw_rad: float, v_mps: float, t_s: float) -> PursuitOutput:
        L = self.lookahead_m(v_mps)  # noqa: N806 - the paper's name
        j, p = self.target(x_m, y_m, L)
        dx, dy = p[0] - x_m, p[1] - y_m
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        lat = -s * dx + c * dy  # signed, left +
        dist2 = max(dx * dx + dy * dy, 1e-6)
        gamma = 2.0 * lat / dist2
        if self._last_gamma is not None and t_s > self._last_t:
            dt = t_s - self._last_t
            raw = (gamma - self._last_gamma) / dt
            tau = self.cfg.dgamma_filter_s
            a = 1.0 if tau <= 0 else 1.0 - math.exp(-dt / tau)
            self._dgdt += a * (raw - self._dgdt)
        self._last_gamma, self._last_t = gamma, t_s
        delta = self.cfg.kp * gamma + self.cfg.kd * self._dgdt
        delta = min(max(delta, -self.max_shaft_rad), self.max_shaft_rad)
        speed = min(self._vs[j], self.speed_cap_mps)
        return PursuitOutput(delta, speed, math.sqrt(dist2), p, j, gamma)
