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
    """The filter. ``initialised`` is False until the first position fix (or :meth:`reset`)."""

    cfg: EkfConfig = field(default_factory=EkfConfig)
    x: np.ndarray = field(default_factory=lambda: np.zeros(3))
    P: np.ndarray = field(default_factory=lambda: np.eye(3))  # noqa: N815 - the usual name
    t_s: float = 0.0
    initialised: bool = False
    heading_known: bool = False
    rejects_in_row: int = 0
    v_mps: float = 0.0  # latest inputs, held between samples
    omega_radps: float = 0.0

    def __post_init__(self) -> None:
        self._q_per_dt0 = np.diag(self.cfg.q_diag) / self.cfg.dt0_s  # Q = this * dt (built once)

    def reset(self, x_m: float, y_m: float, yaw_rad: float, t_s: float) -> None:
        self.x = np.array([x_m, y_m, wrap(yaw_rad)])
        self.P = np.diag(self.cfg.p0_diag).astype(float)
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
        """Advance by ``dt_s`` with the held inputs (no-op for dt <= 0)."""
        if dt_s <= 0.0:
            return
        v, w = self.v_mps, self.omega_radps
        yaw = self.x[2]
        c, s = math.cos(yaw), math.sin(yaw)
        self.x = np.array([self.x[0] + v * c * dt_s, self.x[1] + v * s * dt_s, wrap(yaw + w * dt_s)])
        f = np.array([[1.0, 0.0, -v * s * dt_s], [0.0, 1.0, v * c * dt_s], [0.0, 0.0, 1.0]])
        self.P = f @ self.P @ f.T + self._q_per_dt0 * dt_s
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
            yaw = self.x[2]
            self.reset(x_m - ax * math.cos(yaw) + ay * math.sin(yaw), y_m - ax * math.sin(yaw) - ay * math.cos(yaw),
                       yaw, t_s)
            return True
        self.predict_to(t_s)
        yaw = self.x[2]
        c, s = math.cos(yaw), math.sin(yaw)
        z_pred = np.array([self.x[0] + ax * c - ay * s, self.x[1] + ax * s + ay * c])
        h = np.array([[1.0, 0.0, -ax * s - ay * c], [0.0, 1.0, ax * c - ay * s]])
        r = np.eye(2) * sigma_m**2
        innov = np.array([x_m, y_m]) - z_pred
        ok = self._update(innov, h, r, self.cfg.gate_position)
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
        if not self.heading_known:
            self.x[2] = wrap(yaw_rad)
            self.P[2, :] = 0.0
            self.P[:, 2] = 0.0
            self.P[2, 2] = sigma_rad**2
            self.heading_known = True
            return True
        # H = [0, 0, 1]: the scalar form of the update (the IMU runs at 100 Hz)
        innov = wrap(yaw_rad - self.x[2])
        p = self.P
        s = p[2, 2] + sigma_rad**2
        if not innov * innov / s <= self.cfg.gate_heading:
            return False
        k = p[:, 2] / s
        self.x = self.x + k * innov
        self.x[2] = wrap(self.x[2])
        self.P = p - np.outer(k, p[2, :])
        self.P = 0.5 * (self.P + self.P.T)
        return True

    def _update(self, innov: np.ndarray, h: np.ndarray, r: np.ndarray, gate: float) -> bool:
        s = h @ self.P @ h.T + r
        s_inv = np.linalg.inv(s)
        d2 = float(innov @ s_inv @ innov)
        if not d2 <= gate:
            return False
        k = self.P @ h.T @ s_inv
        self.x = self.x + k @ innov
        self.x[2] = wrap(self.x[2])
        i_kh = np.eye(3) - k @ h
        self.P = i_kh @ self.P @ i_kh.T + k @ r @ k.T  # Joseph form: stays symmetric, positive
        return True

    @property
    def pose(self) -> tuple[float, float, float]:
        return float(self.x[0]), float(self.x[1]), float(self.x[2])
