"""The listening window: every device given, opened through the device layer, heard at once, then closed.

It never moves the kart: the CAN link only receives; over the MCS link only neutral (steer 0,
speed 0) goes out, at 10 Hz, which the MCS echoes in its ``cmmd`` reports when it is in autonomous
mode, and neutral is the last word; the BNO055 gets its IMU mode (as the drive sets it). With
NTRIP corrections the receiver is read first, until the first correction has reached it (see
:meth:`Listening.listen`). Opening errors are InputErrors naming the parameter (``mcs_port``,
``gnss_port``, ``gpsd``, ``imu_port``, ``camera``, ``interface``); a device lost while listening is
in its link's statistics (the checks say "port lost").
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from av4ev_cli.errors import InputError
from av4ev_cli.links.wire import Wire
from av4ev_cli.preflight.observers import (
    CanObserver,
    FrameObserver,
    GnssObserver,
    ImuObserver,
    McsObserver,
    Observer,
)

if TYPE_CHECKING:
    from av4ev_cli.links.imu_link import ImuLink
    from av4ev_cli.links.mcs_link import McsLink

NEUTRAL_PERIOD_S = 0.1
IMU_RATE_HZ = 20.0
NTRIP_WAIT_S = 10.0  # with --ntrip: how long the first correction may take before the window starts
NTRIP_SETTLE_S = 1.0  # then this long for the receiver to use it (an RTK fix comes within ~1 s)
TICK_S = 0.05


class Listening:
    """The links of one preflight, each with its observer: :meth:`open`, :meth:`listen`, :meth:`close`."""

    def __init__(self) -> None:
        self.links: dict[str, tuple[Wire[Any], Observer]] = {}  # "mcs", "can", "gnss", "imu", "camera"
        self._mcs_link: McsLink | None = None
        self._imu_link: ImuLink | None = None
        self.mcs: McsObserver | None = None
        self.can: CanObserver | None = None
        self.gnss: GnssObserver | None = None
        self.imu: ImuObserver | None = None
        self.camera: FrameObserver | None = None

    @classmethod
    def open(cls, cfg: Any) -> Listening:
        """Open every device ``cfg`` (a PreflightConfig) gives; on an error close those already open."""
        heard = cls()
        try:
            heard._open_all(cfg)
        except BaseException:
            heard.close()
            raise
        return heard

    def _open_all(self, cfg: Any) -> None:
        from av4ev_cli.links.camera_link import CameraLink
        from av4ev_cli.links.gnss_link import GnssLink
        from av4ev_cli.links.imu_link import ImuLink
        from av4ev_cli.links.mcs_link import McsLink

        if cfg.mcs_port is not None:
            self._mcs_link = McsLink(cfg.mcs_port)
            self.mcs = self._add("mcs", self._mcs_link, McsObserver())
        if cfg.can_interface is not None:
            self.can = self._open_can(cfg)
        if cfg.gnss_port is not None or cfg.gpsd is not None:
            with _rename("port", "gnss_port"), _rename("baud", "gnss_baud"), _rename("server", "gpsd"):
                link = GnssLink(cfg.gnss_port, cfg.gnss_baud, None if cfg.gnss_port is not None else cfg.gpsd,
                                corrections=cfg.corrections)
            self.gnss = self._add("gnss", link, GnssObserver())
        if cfg.imu_port is not None:
            self._imu_link = ImuLink(cfg.imu_port, rate_hz=IMU_RATE_HZ)
            self.imu = self._add("imu", self._imu_link, ImuObserver(self._imu_link.mode_ok))
        if cfg.camera is not None:
            self.camera = self._add("camera", CameraLink(cfg.camera), FrameObserver())

    def _open_can(self, cfg: Any) -> CanObserver:
        from av4ev_cli.links.can_link import CanLink
        from av4ev_cli.links.dbc import load_dbc

        dbc = load_dbc()
        link = CanLink(cfg.can_interface, cfg.can_channel, cfg.can_bitrate, cfg.can_sample_point)
        obs = CanObserver(dbc, cfg.can_bitrate, cfg.can_interface)
        self.links["can"] = (link, obs)
        obs.counter.attach(link)
        return obs

    def _add(self, name: str, link: Wire[Any], observer: Any) -> Any:
        """``link`` under ``name``, ``observer`` listening to it; returns the observer."""
        self.links[name] = (link, observer)
        link.add_listener(observer)
        return observer

    def listen(self, duration_s: float, corrections: Any = None) -> None:
        """Hear every device for ``duration_s`` (s) at once, sending neutral to the MCS at 10 Hz.

        With ``corrections`` the receiver is read first (its fixes go to the caster as GGA: a VRS
        mountpoint waits for them) until the first correction is forwarded, then a second for the
        receiver to use it; what it said before does not count."""
        if corrections is not None and "gnss" in self.links:
            self.links["gnss"][0].start()
            if corrections.wait_first_frame(NTRIP_WAIT_S):
                time.sleep(NTRIP_SETTLE_S)
        if self._mcs_link is not None:
            self._mcs_link.discard_input()  # reports queued while the port stood open unread are old
        t0 = time.monotonic()
        for link, observer in self.links.values():
            observer.begin(t0)
            if not link.started:
                link.start()
        t_end = t0 + duration_s
        next_neutral = t0
        while (now := time.monotonic()) < t_end:
            if now >= next_neutral:
                self._neutral(now)
                next_neutral = now + NEUTRAL_PERIOD_S
            time.sleep(min(TICK_S, max(0.0, t_end - time.monotonic())))

    def _neutral(self, now: float) -> None:
        if self._mcs_link is None or self.mcs is None:
            return
        self._mcs_link.write(0.0, 0.0)
        if self.mcs.neutral_from is None:
            self.mcs.neutral_from = now

    def close(self) -> None:
        """The last word to the MCS is neutral; the IMU's calibration and the CAN counts are taken; every link
        is closed (a failing close is no verdict)."""
        if self._mcs_link is not None and self.mcs is not None and self.mcs.neutral_from is not None:
            self._mcs_link.write(0.0, 0.0)
        if self._imu_link is not None and self.imu is not None and self._imu_link.started:
            try:
                self.imu.calibration = self._imu_link.read_calibration()
            except Exception:  # noqa: BLE001 - the port went away: no answer (the link's stats say why)
                self.imu.calibration = None
        if self.can is not None:
            self.can.close()
        for link, observer in self.links.values():
            observer.stats = link.stats()
            with contextlib.suppress(Exception):
                link.close()


@contextlib.contextmanager
def _rename(old: str, new: str) -> Iterator[None]:
    """A GNSS source's parameter name as preflight's (``port`` -> ``gnss_port``)."""
    try:
        yield
    except InputError as exc:
        if exc.where == old:
            raise InputError(exc.detail, new) from None
        raise
