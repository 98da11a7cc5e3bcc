"""What a drive session is asked for, and what it asks of whoever runs it.

:class:`DriveRequest` holds a run's choices (the names of ``av4ev drive``'s options, checked already);
:class:`KartRequest` the real kart's devices and arming. The :class:`Operator` is the session's one way to
the person at the kart: warnings, a busy note, the kill-switch question, the preflight table, and the
caller's names for the core's parameters in error messages. :class:`Headless` is an operator for runs
nobody watches.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

BackendName = Literal["sim", "kart", "replay"]
Step = Literal["files", "race line", "corrections", "preflight", "kart"]  # where a session step may refuse input


@dataclass(frozen=True)
class KartRequest:
    """``--backend kart``: the devices (named as preflight's options), the preflight before arming, arming."""

    mcs_port: str
    camera: str | None = None
    gnss_port: str | None = None
    gnss_baud: int = 115200
    gpsd: str | None = None  # HOST:PORT
    imu_port: str | None = None
    auto_rearm: bool = False  # --arm: the emulator or the kart on stands (re-arms itself after a stop)
    kill_switch_tested: bool = False  # --kill-switch-tested; else the operator is asked
    preflight_duration_s: float = 5.0
    skip_preflight: bool = False  # drive even when a preflight check fails (the log says so)
    corrections: Any = None  # a gnss.corrections.CorrectionsConfig (--ntrip), started before the preflight

    def devices(self) -> dict[str, Any]:
        """The device fields as :class:`av4ev_cli.preflight.PreflightConfig` names them."""
        return {"mcs_port": self.mcs_port, "gnss_port": self.gnss_port, "gnss_baud": self.gnss_baud,
                "gpsd": self.gpsd, "imu_port": self.imu_port, "camera": self.camera}


@dataclass(frozen=True)
class DriveRequest:
    """One run: the mode, the files by name or path, the backend, the limits; ``replay_input`` the
    ``--log-raw`` log of ``backend="replay"``, ``kart`` the devices of ``backend="kart"``."""

    mode: str  # "pursuit" or "reactive"
    backend: BackendName = "sim"
    track: str = "purdue-gp"
    raceline: Path | None = None
    vehicle: str = "av4ev-gokart"
    calibration: str = "oakd-bev"
    config: Path | None = None
    replay_input: Path | None = None
    kart: KartRequest | None = None
    laps: int = 3
    duration_s: float | None = None
    max_speed_mps: float | None = None  # None: the config's, else the vehicle's
    seed: int = 0
    realtime: bool = False
    log_raw: bool = False
    sim_faults: tuple[str, ...] = field(default_factory=tuple)  # KIND@T:D specs (sim.faults)
    log_ros2: Path | None = None  # --log-ros2: the same run as a ROS 2 bag beside the log
    replay_topics: tuple[tuple[str, str], ...] = ()  # --topic ROLE=/name of a replayed ROS 2 recording


class Operator(Protocol):
    """Whoever runs the session (the terminal: ``cli/drive_view.py``)."""

    def warn(self, message: str) -> None:
        """One line the operator should read (a replayed log cut short, a preflight overridden)."""
        ...

    def busy(self, message: str) -> AbstractContextManager[Any]:
        """Around a step that takes a while (the race line)."""
        ...

    def named(self, step: Step) -> AbstractContextManager[Any]:
        """Around a step: the caller may rename the core's parameters in its InputErrors (to option names)."""
        ...

    def kill_switch_answer(self, tested: bool) -> str:
        """How the kill-switch test was confirmed: "flag" (``tested``), "prompt" (asked, and yes) or "no"."""
        ...

    def preflight_started(self, duration_s: float) -> None: ...

    def preflight_done(self, result: Any) -> None:
        """The preflight's verdict (a :class:`av4ev_cli.preflight.PreflightResult`)."""
        ...


class Headless:
    """An operator for runs nobody watches: warnings are kept in ``warnings``, nothing is asked."""

    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warn(self, message: str) -> None:
        self.warnings.append(message)

    @contextlib.contextmanager
    def busy(self, message: str) -> Iterator[None]:
        yield

    @contextlib.contextmanager
    def named(self, step: Step) -> Iterator[None]:
        yield

    def kill_switch_answer(self, tested: bool) -> str:
        return "flag" if tested else "no"

    def preflight_started(self, duration_s: float) -> None:
        pass

    def preflight_done(self, result: Any) -> None:
        pass
