"""``--sim-fault`` specs: ``KIND@T:D`` (a fault from T for D seconds) or ``imu-bias@T:RAD``.

Kinds: gnss-dropout, gnss-float (RTK float: noisier fixes, reported as float), camera-freeze,
mcs-silent, sensor-nan (GNSS, IMU and wheel speed give NaN), imu-bias (RAD added to the IMU yaw
from T on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from av4ev_cli.errors import InputError

KINDS = ("gnss-dropout", "gnss-float", "camera-freeze", "imu-bias", "mcs-silent", "sensor-nan")


@dataclass(frozen=True)
class Fault:
    kind: str
    t_s: float
    value: float  # duration (s), or the bias (rad) for imu-bias

    def active(self, t_s: float) -> bool:
        if self.kind == "imu-bias":
            return t_s >= self.t_s
        return self.t_s <= t_s < self.t_s + self.value


def parse_fault(spec: str, where: str = "sim_fault") -> Fault:
    kind, at, rest = spec.partition("@")
    t_text, colon, v_text = rest.partition(":")
    if kind not in KINDS or not at or not colon:
        raise InputError(f"expected KIND@T:D with KIND one of {', '.join(KINDS)} (imu-bias@T:RAD), got {spec!r}",
                         where)
    try:
        t, v = float(t_text), float(v_text)
    except ValueError:
        raise InputError(f"T and D must be numbers, got {spec!r}", where) from None
    if not (math.isfinite(t) and math.isfinite(v)) or t < 0 or (kind != "imu-bias" and v <= 0):
        raise InputError(f"T must be >= 0 and D > 0 (finite), got {spec!r}", where)
    return Fault(kind, t, v)


@dataclass
class Faults:
    items: tuple[Fault, ...] = ()

    def active(self, kind: str, t_s: float) -> bool:
        return any(f.kind == kind and f.active(t_s) for f in self.items)

    def imu_bias_rad(self, t_s: float) -> float:
        return sum(f.value for f in self.items if f.kind == "imu-bias" and f.active(t_s))
