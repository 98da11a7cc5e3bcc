"""The drive's log: an MCAP file written with the Foxglove SDK (typed protobuf channels + JSON channels).

Typed channels (``foxglove.messages``, protobuf): ``/gnss/fix`` LocationFix, ``/ekf/pose`` PoseInFrame,
``/tf`` FrameTransform (map -> base_link), ``/perception/scan`` LaserScan, ``/camera/image/compressed``
CompressedImage (JPEG, decimated), ``/scene`` SceneUpdate (edges and race line, entity ``track``, once a
second; the lookahead point). JSON channels: ``/drive/command``, ``/mcs/feedback``, ``/drive/watchdog``,
``/drive/timing``, ``/sim/truth`` (with ``--log-raw`` also ``/raw/imu``, ``/raw/gnss``; on the kart with
``--ntrip`` ``/ntrip/event``), each with a complete JSON Schema (:mod:`av4ev_cli.log.channel_schemas`). Metadata record ``av4ev`` (version, seed, mode, ...) and
attachments (the track, vehicle, calibration and config files) make the run repeatable. With ``ros2`` a second
sink writes the same run as a ROS 2 bag (:class:`~av4ev_cli.log.ros2_bag.Ros2RunLog`, ``drive --log-ros2``).

Chunks are small and flushed at least every ``flush_s`` wall seconds, so ``kill -9`` loses about a
second. Log times are ``t0_ns`` plus the loop's seconds. The caller checks the output path with
:func:`av4ev_cli.files.check_output` first. The file is a :class:`~av4ev_cli.log.log_file.LogFile`: an old
file of that name is replaced only once the new log is whole, and a failed write ends the run in one line
(raised by :meth:`RunLog.maybe_flush`, which the loop calls every tick).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np

from av4ev_cli.errors import WorkFailed
from av4ev_cli.interrupts import held
from av4ev_cli.jsonsafe import finite_json
from av4ev_cli.log.channel_schemas import CHANNELS, DRIVE_TOPICS, RAW_TOPICS, SENSORS, schema_bytes
from av4ev_cli.log.log_file import LogFile

MAP_FRAME, BASE_FRAME = "map", "base_link"
RAW_IMAGE_TOPIC = "/camera/image/raw"


def _quat_yaw(yaw_rad: float) -> Any:
    from foxglove.messages import Quaternion

    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw_rad / 2.0), w=math.cos(yaw_rad / 2.0))


_M = TypeVar("_M", bound=Callable[..., Any])


def _held(method: _M) -> _M:
    """The method runs with Ctrl-C and SIGTERM held (:mod:`av4ev_cli.interrupts`): raised after the SDK returns,
    never inside its write callback, which would leave the log unfinishable."""

    @functools.wraps(method)
    def call(self: RunLog, *args: Any, **kwargs: Any) -> Any:
        with held:
            return method(self, *args, **kwargs)

    return cast(_M, call)


class RunLog:
    """One run's MCAP file; every ``t_s`` is seconds on the loop's clock.

    ``sensors``: the sensors the run's watchdog watches (``/drive/timing``'s ``ages_s``); ``extra_topics``: JSON
    channels of :data:`~av4ev_cli.log.channel_schemas.CHANNELS` beyond the drive's own (``/ntrip/event``).
    """

    @_held
    def __init__(self, path: Path | str, metadata: dict[str, str], attachments: Sequence[tuple[str, str, bytes]] = (),
                 t0_ns: int | None = None, image_hz: float = 2.0, flush_s: float = 1.0, raw: bool = False,
                 extra_topics: Sequence[str] = (), sensors: Sequence[str] = SENSORS, ros2: Path | None = None) -> None:
        import foxglove
        from foxglove import channels as ch
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self.path = Path(path)
        self.t0_ns = time.time_ns() if t0_ns is None else int(t0_ns)
        self.ctx = foxglove.Context()
        opts = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=256 * 1024, profile="")
        self.file = LogFile(self.path)
        try:
            self.writer = foxglove.open_mcap(self.file, context=self.ctx, writer_options=opts)
        except Exception as exc:  # foxglove raises its own error types
            self.file.discard()
            raise WorkFailed(f"could not open the log {self.path}: {exc}") from None
        c = self.ctx
        self.fix = ch.LocationFixChannel("/gnss/fix", context=c)
        self.pose_ch = ch.PoseInFrameChannel("/ekf/pose", context=c)
        self.tf = ch.FrameTransformChannel("/tf", context=c)
        self.scan_ch = ch.LaserScanChannel("/perception/scan", context=c)
        self.image_ch = ch.CompressedImageChannel("/camera/image/compressed", context=c)
        self.scene_ch = ch.SceneUpdateChannel("/scene", context=c)
        topics = (*DRIVE_TOPICS, *(RAW_TOPICS if raw else ()), *extra_topics)
        self.json = {t: foxglove.Channel(t, schema=foxglove.Schema(name=CHANNELS[t].schema_name, encoding="jsonschema",
                                                                  data=schema_bytes(t, sensors)),
                                         message_encoding="json", context=c)
                     for t in topics}
        self.raw_image_ch = ch.RawImageChannel(RAW_IMAGE_TOPIC, context=c) if raw else None
        self.writer.write_metadata("av4ev", {**{k: str(v) for k, v in metadata.items()}, "t0_ns": str(self.t0_ns)})
        for name, media, data in attachments:
            self.writer.attach(log_time=self.t0_ns, create_time=self.t0_ns, name=name, media_type=media, data=data)
        if self.file.error is not None:  # no room even for the attachments: nothing worth keeping
            self.file.discard()
            self.file.check()
        self.image_period_s = 1.0 / image_hz if image_hz > 0 else math.inf
        self._last_image = -math.inf
        self._flush_s = flush_s
        self._last_flush = time.monotonic()
        self.closed = False
        self.server: Any = None
        self.relay: Any = None
        self._served_host = ""
        self.ros2: Any = None  # the second sink: a Ros2RunLog, opened last (nothing to undo if it fails)
        if ros2 is not None:
            from av4ev_cli.log.ros2_bag import Ros2RunLog

            try:
                self.ros2 = Ros2RunLog(ros2, self.t0_ns, {k: str(v) for k, v in metadata.items()})
            except BaseException:
                self.writer.close()
                self.file.discard()
                raise

    def serve(self, host: str, port: int) -> int:
        """Serve the same channels live over the Foxglove WebSocket protocol; returns the port bound."""
        import foxglove

        try:
            self.server = foxglove.start_server(name="av4ev drive", host=host, port=port, context=self.ctx)
        except Exception as exc:
            raise WorkFailed(f"could not start the Foxglove server on {host}:{port}: {exc}") from None
        self._served_host = host
        return int(self.server.port)

    def relay_legacy(self, host: str, port: int) -> int:
        """Relay viewers that ask for ``foxglove.websocket.v1`` to the server :meth:`serve` started (call it first);
        returns the port bound (:mod:`av4ev_cli.log.legacy_relay`)."""
        from av4ev_cli.log.legacy_relay import LegacyRelay

        assert self.server is not None, "serve() first"
        upstream = "127.0.0.1" if self._served_host in ("0.0.0.0", "::", "") else self._served_host
        upstream = f"[{upstream}]" if ":" in upstream else upstream  # an IPv6 address in a URL
        self.relay = LegacyRelay(host, port, f"ws://{upstream}:{int(self.server.port)}")
        return self.relay.start()

    # --- helpers --------------------------------------------------------------
    def ns(self, t_s: float) -> int:
        return self.t0_ns + int(round(t_s * 1e9))

    def _ts(self, t_s: float) -> Any:
        from foxglove.messages import Timestamp

        n = self.ns(t_s)
        return Timestamp(sec=n // 1_000_000_000, nsec=n % 1_000_000_000)

    @_held
    def maybe_flush(self) -> None:
        """Flush the chunk when the last flush is ``flush_s`` old; WorkFailed once a write has failed."""
        now = time.monotonic()
        if now - self._last_flush >= self._flush_s:
            self.writer.flush()
            self._last_flush = now
        self.file.check()
        if self.ros2 is not None:
            self.ros2.check()

    # --- typed channels ---------------------------------------------------------
    @_held
    def gnss(self, t_s: float, lat_deg: float, lon_deg: float, alt_m: float, sigma_m: float) -> None:
        from foxglove.messages import LocationFix, LocationFixPositionCovarianceType

        var = sigma_m * sigma_m if math.isfinite(sigma_m) else 0.0
        self.fix.log(LocationFix(timestamp=self._ts(t_s), frame_id="gnss", latitude=lat_deg, longitude=lon_deg,
                                 altitude=alt_m, position_covariance=[var, 0, 0, 0, var, 0, 0, 0, 4 * var],
                                 position_covariance_type=LocationFixPositionCovarianceType.DiagonalKnown),
                     log_time=self.ns(t_s))
        if self.ros2 is not None:
            self.ros2.gnss(t_s, lat_deg, lon_deg, alt_m, sigma_m)

    @_held
    def pose(self, t_s: float, x_m: float, y_m: float, yaw_rad: float) -> None:
        from foxglove.messages import FrameTransform, Pose, PoseInFrame, Vector3

        q = _quat_yaw(yaw_rad)
        ts, ns = self._ts(t_s), self.ns(t_s)
        self.pose_ch.log(PoseInFrame(timestamp=ts, frame_id=MAP_FRAME,
                                     pose=Pose(position=Vector3(x=x_m, y=y_m, z=0.0), orientation=q)), log_time=ns)
        self.tf.log(FrameTransform(timestamp=ts, parent_frame_id=MAP_FRAME, child_frame_id=BASE_FRAME,
                                   translation=Vector3(x=x_m, y=y_m, z=0.0), rotation=q), log_time=ns)
        if self.ros2 is not None:
            self.ros2.pose(t_s, x_m, y_m, yaw_rad)

    @_held
    def scan(self, t_s: float, angles_rad: np.ndarray, ranges_m: np.ndarray, offset_xy_m: tuple[float, float]) -> None:
        from foxglove.messages import LaserScan, Pose, Vector3

        r = np.asarray(ranges_m, dtype=float)  # NaN: the ray never entered the camera's view (not drawn)
        self.scan_ch.log(LaserScan(timestamp=self._ts(t_s), frame_id=BASE_FRAME,
                                   pose=Pose(position=Vector3(x=offset_xy_m[0], y=offset_xy_m[1], z=0.0),
                                             orientation=_quat_yaw(0.0)),
                                   start_angle=float(angles_rad[0]), end_angle=float(angles_rad[-1]),
                                   ranges=r.tolist(), intensities=[]), log_time=self.ns(t_s))
        if self.ros2 is not None:
            self.ros2.scan(t_s, angles_rad, ranges_m, offset_xy_m)

    @_held
    def image(self, t_s: float, bgr: np.ndarray, force: bool = False) -> bool:
        """A JPEG of the frame, at most ``image_hz`` a second unless ``force`` (logs every frame)."""
        if not force and t_s - self._last_image < self.image_period_s:
            return False
        import cv2
        from foxglove.messages import CompressedImage

        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 80])
        if not ok:
            return False
        self._last_image = t_s
        jpeg = buf.tobytes()
        self.image_ch.log(CompressedImage(timestamp=self._ts(t_s), frame_id="camera", data=jpeg,
                                          format="jpeg"), log_time=self.ns(t_s))
        if self.ros2 is not None:
            self.ros2.image(t_s, jpeg)
        return True

    @_held
    def raw_image(self, t_s: float, bgr: np.ndarray, received_s: float | None = None) -> None:
        """Every frame, uncompressed (``--log-raw``), so a replay sees exactly what perception saw.

        The message timestamp is the capture time ``t_s``; the log time is when the loop got it.
        """
        from foxglove.messages import RawImage

        if self.raw_image_ch is None:
            return
        h, w = bgr.shape[:2]
        self.raw_image_ch.log(RawImage(timestamp=self._ts(t_s), frame_id="camera", width=w, height=h,
                                       encoding="bgr8", step=3 * w, data=np.ascontiguousarray(bgr).tobytes()),
                              log_time=self.ns(t_s if received_s is None else received_s))
        if self.ros2 is not None:
            self.ros2.raw_image(t_s, bgr, received_s)

    @_held
    def scene_static(self, t_s: float, lines: dict[str, tuple[np.ndarray, tuple[float, float, float]]]) -> None:
        """Polylines (closed loops) of entity ``track``, which each call replaces: name -> ((N, 2) points, rgb)."""
        from foxglove.messages import Color, LinePrimitive, LinePrimitiveLineType, Point3, SceneEntity, SceneUpdate

        prims = [LinePrimitive(type=LinePrimitiveLineType.LineLoop, thickness=2.0, scale_invariant=True,
                               points=[Point3(x=float(x), y=float(y), z=0.0) for x, y in pts],
                               color=Color(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0))
                 for pts, rgb in lines.values()]
        self.scene_ch.log(SceneUpdate(entities=[SceneEntity(timestamp=self._ts(t_s), frame_id=MAP_FRAME, id="track",
                                                            lines=prims)]), log_time=self.ns(t_s))

    @_held
    def lookahead(self, t_s: float, x_m: float, y_m: float) -> None:
        from foxglove.messages import Color, Duration, Pose, SceneEntity, SceneUpdate, SpherePrimitive, Vector3

        sphere = SpherePrimitive(pose=Pose(position=Vector3(x=x_m, y=y_m, z=0.2), orientation=_quat_yaw(0.0)),
                                 size=Vector3(x=0.4, y=0.4, z=0.4), color=Color(r=1.0, g=0.3, b=0.1, a=1.0))
        self.scene_ch.log(SceneUpdate(entities=[SceneEntity(timestamp=self._ts(t_s), frame_id=MAP_FRAME,
                                                            id="lookahead", lifetime=Duration(sec=1, nsec=0),
                                                            spheres=[sphere])]), log_time=self.ns(t_s))

    # --- JSON channels ------------------------------------------------------------
    @_held
    def record(self, topic: str, t_s: float, payload: dict[str, Any]) -> None:
        """A JSON message on one of the log's JSON channels (its fields: their schema); NaN becomes null."""
        self.json[topic].log(finite_json({"t_s": round(t_s, 6), **payload}), log_time=self.ns(t_s))
        if self.ros2 is not None:
            self.ros2.record(topic, t_s, payload)

    @_held
    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.relay is not None:
            self.relay.stop()
            self.relay = None
        if self.server is not None:
            self.server.stop()
            self.server = None
        try:
            try:
                self.writer.close()
            except Exception as exc:
                self.file.check()  # a failed write says more than the SDK
                raise WorkFailed(f"could not finish the log {self.path}: {exc}") from None
            self.file.finish()
        finally:
            if self.ros2 is not None:
                self.ros2.close()

