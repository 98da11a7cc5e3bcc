"""Localisation: an EKF on [x, y, yaw] with wheel speed and yaw rate as inputs (the paper's, errata fixed).

* Prediction: x += v cos(yaw) dt, y += v sin(yaw) dt, yaw += omega dt; process noise
  Q = diag(q) * dt / dt0, so the filter does not depend on how often it predicts.
* Updates: GNSS position (with the antenna's lever arm from the rear-axle centre) and heading
  (IMU or dual-antenna GNSS). The innovation is z_obs - z_pred (the paper has the sign the wrong
  way round), the heading innovation wrapped to (-pi, pi].
* Each update is gated by its Mahalanobis distance: 9.21 (2 dof, 99 %) for position, 6.63 (1 dof)
  for heading. Rejected updates leave the state alone; during dropouts it only predicts.
* Every sample carries its own timestamp; :meth:`Ekf.predict_to` brings the state there first.

Frames: local ENU metres; yaw counter-clockwise from east (rad). The state is the rear-axle centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from av4ev_cli.drive.drive_config import EkfConfig
from av4ev_cli.geo import wrap_pi

wrap = wrap_pi  # (-pi, pi], radians


@dataclass
class Ekf:
    """The filter. ``initialised`` is False until the first position fix (or :meth:`reset`).

    The state and the (symmetric) covariance are kept as floats, the 3x3 algebra written out: the filter runs
    several times a tick, where small numpy matrices cost more than the arithmetic. :attr:`x` and :attr:`P` give
    (and take) them as arrays.
    """

    cfg: EkfConfig = field(default_factory=EkfConfig)
    t_s: float = 0.0
    initialised: bool = False
    heading_known: bool = False
    rejects_in_row: int = 0
    v_mps: float = 0.0  # latest inputs, held between samples
    omega_radps: float = 0.0

    def __post_init__(self) -> None:
        q = [float(v) / self.cfg.dt0_s for v in self.cfg.q_diag]  # Q = diag(q) dt (built once)
        self._q0, self._q1, self._q2 = q
        self._x = [0.0, 0.0, 0.0]  # x_m, y_m, yaw_rad
        self._p = [1.0, 0.0, 0.0, 1.0, 0.0, 1.0]  # P00, P01, P02, P11, P12, P22

    @property
    def x(self) -> np.ndarray:
        """The state [x_m, y_m, yaw_rad] (a copy)."""
        return np.array(self._x)

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self._x = [float(v) for v in np.asarray(value, dtype=float).reshape(3)]

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the usual name
        """The covariance (3, 3) (a copy; set it whole)."""
        p00, p01, p02, p11, p12, p22 = self._p
        return np.array([[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]])

    @P.setter
    def P(self, value: np.ndarray) -> None:  # noqa: N802
        a = np.asarray(value, dtype=float).reshape(3, 3)
        a = 0.5 * (a + a.T)
        self._p = [float(a[0, 0]), float(a[0, 1]), float(a[0, 2]), float(a[1, 1]), float(a[1, 2]), float(a[2, 2])]

    def reset(self, x_m: float, y_m: float, yaw_rad: float, t_s: float) -> None:
        self._x = [float(x_m), float(y_m), wrap(yaw_rad)]
        d0, d1, d2 = (float(v) for v in self.cfg.p0_diag)
        self._p = [d0, 0.0, 0.0, d1, 0.0, d2]
        self.t_s = t_s
        self.initialised = True
        self.rejects_in_row = 0

    def set_inputs(self, v_mps: float | None = None, omega_radps: float | None = None) -> None:
        """Latest wheel speed (m/s) and yaw rate (rad/s); non-finite values are ignored."""
        if v_mps is not None and math.isfinite(v_mps):
            self.v_mps = float(v_mps)
        if omega_radps is not None and math.isfinite(omega_radps):
            self.omega_radps = float(omega_radps)

    def predict(self, dt_s: float) -> None:
        """Advance by ``dt_s`` with the held inputs (no-op for dt <= 0): P = F P F^T + Q dt with
        F = [[1, 0, a], [0, 1, b], [0, 0, 1]], a = -v sin(yaw) dt, b = v cos(yaw) dt."""
        if dt_s <= 0.0:
            return
        v, w = self.v_mps, self.omega_radps
        x, y, yaw = self._x
        c, s = math.cos(yaw), math.sin(yaw)
        self._x = [x + v * c * dt_s, y + v * s * dt_s, wrap(yaw + w * dt_s)]
        a, b = -v * s * dt_s, v * c * dt_s
        p00, p01, p02, p11, p12, p22 = self._p
        q02, q12 = p02 + a * p22, p12 + b * p22  # (F P) [0, 2], [1, 2]
        self._p = [p00 + a * p02 + a * q02 + self._q0 * dt_s, p01 + b * p02 + a * q12, q02,
                   p11 + b * p12 + b * q12 + self._q1 * dt_s, q12, p22 + self._q2 * dt_s]
        self.t_s += dt_s

    def predict_to(self, t_s: float) -> None:
        """Predict up to time ``t_s`` (s); samples older than the state are used as if now."""
        if self.initialised:
            self.predict(t_s - self.t_s)
        else:
            self.t_s = max(self.t_s, t_s)

    def update_position(self, t_s: float, x_m: float, y_m: float, sigma_m: float,
                        lever_m: tuple[float, float] = (0.0, 0.0)) -> bool:
        """GNSS antenna position at ``t_s``; ``lever_m`` is the antenna's (x, y) in the vehicle frame.

        Returns True if the fix was used. Before the first fix (or after many rejects in a row)
        the filter is (re)initialised on it.
        """
        if not (math.isfinite(x_m) and math.isfinite(y_m) and math.isfinite(sigma_m) and sigma_m > 0):
            return False
        ax, ay = lever_m
        if not self.initialised:
            yaw = self._x[2]
            self.reset(x_m - ax * math.cos(yaw) + ay * math.sin(yaw), y_m - ax * math.sin(yaw) - ay * math.cos(yaw),
                       yaw, t_s)
            return True
        self.predict_to(t_s)
        px, py, yaw = self._x
        c, s = math.cos(yaw), math.sin(yaw)
        ok = self._update_position(x_m - (px + ax * c - ay * s), y_m - (py + ax * s + ay * c),
                                   -ax * s - ay * c, ax * c - ay * s, sigma_m * sigma_m)
        if ok:
            self.rejects_in_row = 0
        else:
            self.rejects_in_row += 1
            if self.rejects_in_row >= self.cfg.reset_after_rejects:
                self.reset(x_m - ax * c + ay * s, y_m - ax * s - ay * c, yaw, t_s)
                return True
        return ok

    def update_heading(self, t_s: float, yaw_rad: float, sigma_rad: float) -> bool:
        """Heading (rad, CCW from east) at ``t_s``. The first one sets the heading outright."""
        if not (math.isfinite(yaw_rad) and math.isfinite(sigma_rad) and sigma_rad > 0):
            return False
        self.predict_to(t_s)
        p00, p01, p02, p11, p12, p22 = self._p
        if not self.heading_known:
            self._x[2] = wrap(yaw_rad)
            self._p = [p00, p01, 0.0, p11, 0.0, sigma_rad**2]
            self.heading_known = True
            return True
        # H = [0, 0, 1]: the scalar form of the update (the IMU runs at 100 Hz)
        x, y, yaw = self._x
        innov = wrap(yaw_rad - yaw)
        s = p22 + sigma_rad**2
        if not innov * innov / s <= self.cfg.gate_heading:
            return False
        k0, k1, k2 = p02 / s, p12 / s, p22 / s
        self._x = [x + k0 * innov, y + k1 * innov, wrap(yaw + k2 * innov)]
        self._p = [p00 - k0 * p02, p01 - 0.5 * (k0 * p12 + k1 * p02), p02 - 0.5 * (k0 * p22 + k2 * p02),
                   p11 - k1 * p12, p12 - 0.5 * (k1 * p22 + k2 * p12), p22 - k2 * p22]
        return True

    def _update_position(self, e0: float, e1: float, h02: float, h12: float, r: float) -> bool:
        """The position update: innovation (e0, e1) m, H = [[1, 0, h02], [0, 1, h12]], R = r I (m^2); the gate on
        the Mahalanobis distance, then the Joseph form (it stays symmetric and positive)."""
        p00, p01, p02, p11, p12, p22 = self._p
        # P H^T (3 x 2) and S = H P H^T + R (2 x 2, symmetric)
        a00, a10, a20 = p00 + p02 * h02, p01 + p12 * h02, p02 + p22 * h02
        a01, a11, a21 = p01 + p02 * h12, p11 + p12 * h12, p12 + p22 * h12
        s00, s01, s11 = a00 + h02 * a20 + r, a01 + h02 * a21, a11 + h12 * a21 + r
        det = s00 * s11 - s01 * s01
        if not det > 0.0:
            return False
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        if not e0 * (i00 * e0 + i01 * e1) + e1 * (i01 * e0 + i11 * e1) <= self.cfg.gate_position:
            return False
        k = [(a00 * i00 + a01 * i01, a00 * i01 + a01 * i11), (a10 * i00 + a11 * i01, a10 * i01 + a11 * i11),
             (a20 * i00 + a21 * i01, a20 * i01 + a21 * i11)]  # K = P H^T S^-1 (3 x 2)
        x, y, yaw = self._x
        self._x = [x + k[0][0] * e0 + k[0][1] * e1, y + k[1][0] * e0 + k[1][1] * e1,
                   wrap(yaw + k[2][0] * e0 + k[2][1] * e1)]
        h = ((1.0, 0.0, h02), (0.0, 1.0, h12))
        m = [[(1.0 if i == j else 0.0) - k[i][0] * h[0][j] - k[i][1] * h[1][j] for j in range(3)] for i in range(3)]
        p = ((p00, p01, p02), (p01, p11, p12), (p02, p12, p22))
        mp = [[sum(m[i][n] * p[n][j] for n in range(3)) for j in range(3)] for i in range(3)]

        def joseph(i: int, j: int) -> float:  # (I - K H) P (I - K H)^T + K R K^T
            return sum(mp[i][n] * m[j][n] for n in range(3)) + r * (k[i][0] * k[j][0] + k[i][1] * k[j][1])

        self._p = [joseph(0, 0), joseph(0, 1), joseph(0, 2), joseph(1, 1), joseph(1, 2), joseph(2, 2)]
        return True

    @property
    def pose(self) -> tuple[float, float, float]:
        x, y, yaw = self._x
        return x, y, yaw
