"""Opening CAN buses (python-can), reading recorded logs by suffix, writing logs by suffix.

* :func:`open_bus`: interface/channel/bitrate as python-can names them, plus a sample point for
  the interfaces that take a bit timing (slcan, pcan: an 8 MHz clock). The kart's bxCAN uses 1 us
  quanta, segments 11 and 8, SJW 1: a 60% sample point at 50 kbit/s.
* reading recorded logs is :mod:`av4ev_cli.links.can_logs` (``read_log``).
* :func:`open_writer`: the same formats for writing; .mcap through the one MCAP logger.

CAN frames in MCAP (topic ``/can/<MessageName>``, ``/can/raw/0x123`` for unknown IDs,
``/can/error`` for error frames): ``{"id", "extended", "dlc", "data" (hex), "error_frame",
"signals" (decoded, or null), "malformed"}``.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.links.can_logs import CAN_TOPIC, READ_SUFFIXES, check_suffix, one_line

WRITE_SUFFIXES = READ_SUFFIXES
F_CLOCK_HZ = 8_000_000  # the clock python-can's slcan and pcan bit timings are given in
TIMING_INTERFACES = ("slcan", "pcan")
FIRMWARE_SAMPLE_POINT_PCT = 60.0
LOG_SYNC_S = 0.5  # a killed monitor loses at most this (plus one drawing tick) of its --log
PTY_SLEEP_S = 0.05  # a pty needs no settle time; a real adapter gets python-can's default

FRAME_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "id": {"type": "integer"}, "extended": {"type": "boolean"}, "dlc": {"type": "integer"},
        "data": {"type": "string", "description": "payload, hex"}, "error_frame": {"type": "boolean"},
        "signals": {"type": ["object", "null"]}, "malformed": {"type": "boolean"},
    },
}


def bit_timing(bitrate: int, sample_point_pct: float) -> Any:
    """A python-can BitTiming on an 8 MHz clock with the sample point nearest ``sample_point_pct`` and SJW 1."""
    import can

    if not 50.0 <= sample_point_pct < 100.0:
        raise InputError(f"must be a percentage from 50 to below 100, got {sample_point_pct}", "sample_point")
    try:
        t = can.BitTiming.from_sample_point(f_clock=F_CLOCK_HZ, bitrate=bitrate, sample_point=sample_point_pct)
        return can.BitTiming(f_clock=F_CLOCK_HZ, brp=t.brp, tseg1=t.tseg1, tseg2=t.tseg2, sjw=1)
    except ValueError as exc:
        raise InputError(f"no bit timing for {bitrate} bit/s at {sample_point_pct}%: {exc}", "sample_point") from None


def _is_pty(channel: str) -> bool:
    try:
        return os.path.realpath(channel.split("@")[0]).startswith("/dev/pts/")
    except (OSError, ValueError):
        return False


def open_bus(interface: str, channel: str | None, bitrate: int = 50000, sample_point_pct: float | None = None,
             receive_own_messages: bool = False) -> Any:
    """Open a python-can bus. InputError (one line) for a bad interface, channel or timing."""
    import can

    valid = sorted(can.VALID_INTERFACES)
    if interface not in valid:
        raise InputError(f"expected one of {', '.join(valid)}, got {interface!r}", "interface")
    if bitrate <= 0:
        raise InputError(f"must be > 0, got {bitrate}", "bitrate")
    kwargs: dict[str, Any] = {"interface": interface, "bitrate": bitrate}
    if interface == "virtual":
        kwargs["channel"] = channel or "av4ev"
        kwargs["receive_own_messages"] = receive_own_messages
    else:
        if not channel:
            raise InputError(f"the {interface} interface needs a channel (a device or port)", "channel")
        kwargs["channel"] = channel
    if sample_point_pct is not None and interface != "virtual":
        if interface not in TIMING_INTERFACES:
            hint = (f"; set it with: ip link set {channel} type can bitrate {bitrate} sample-point "
                    f"{sample_point_pct / 100:.3f}" if interface == "socketcan" else "")
            raise InputError(f"the {interface} interface takes no sample point through python-can{hint}", "sample_point")
        kwargs["timing"] = bit_timing(bitrate, sample_point_pct)
        del kwargs["bitrate"]
    if interface == "slcan" and channel and _is_pty(channel):
        kwargs["sleep_after_open"] = PTY_SLEEP_S
    try:
        if interface == "slcan":
            del kwargs["interface"]
            return _robust_slcan()(**kwargs)
        return can.Bus(**kwargs)
    except can.CanInterfaceNotImplementedError as exc:
        raise InputError(f"interface not available here: {exc}", "interface") from None
    except (can.CanError, OSError, ValueError, TypeError) as exc:
        raise InputError(f"cannot open {interface} channel {channel}: {one_line(exc)}", "channel") from None


def _robust_slcan() -> Any:
    """python-can's slcan bus, made to survive bytes that are not ASCII on the line.

    python-can keeps such bytes in its line buffer and then fails on every later read; here the
    line is thrown away (the error still reaches the Notifier, which counts it as dropped).
    """
    from can.interfaces.slcan import slcanBus

    class RobustSlcanBus(slcanBus):
        def _read(self, timeout: float | None) -> str | None:
            try:
                return super()._read(timeout)
            except can_errors() as exc:
                if isinstance(exc.__cause__, UnicodeDecodeError):
                    self._buffer.clear()
                raise

    return RobustSlcanBus


def can_errors() -> type[Exception]:
    import can

    return can.CanOperationError


def frame_topic(name: str | None, frame_id: int, error_frame: bool) -> str:
    """The MCAP topic of a frame: /can/NAME, /can/raw/0x123 for unknown IDs, /can/error."""
    if error_frame:
        return CAN_TOPIC + "error"
    return CAN_TOPIC + (name if name else f"raw/0x{frame_id:03X}")


class _LogWriter:
    """A ``--log`` file written frame by frame (python-can listener style), thread-safe, in place for a new file
    and beside an existing one until it is whole (files.ReplaceWhenWhole): :meth:`stop` puts it in place,
    :meth:`abort` leaves the earlier file as it was."""

    def __init__(self, path: Path) -> None:
        from av4ev_cli.files import ReplaceWhenWhole

        self.path = path
        self.file = ReplaceWhenWhole(path)
        self._lock = threading.Lock()  # frames come from the Notifier thread, sync() from the drawing one

    def on_message_received(self, msg: Any) -> None:
        with self._lock:
            self._write(msg)

    def __call__(self, msg: Any) -> None:
        self.on_message_received(msg)

    def sync(self) -> None:
        with self._lock:
            self._sync()

    def failed(self, exc: BaseException) -> str:
        """One line for a write that failed (disk full, device gone): the run stops there."""
        from av4ev_cli.files import WriteFailed

        if isinstance(exc, WriteFailed) and exc.errno:  # the MCAP logger's own: it names the temporary file
            why = os.strerror(exc.errno)
        else:
            why = getattr(exc, "strerror", None) or one_line(exc)
        kept = f"; the earlier {self.path} was left as it was" if self.file.replacing else ""
        return f"could not write {self.path}: {why}; stopped{kept}"

    def stop(self) -> None:
        """Close the file and put it in place; WorkFailed (one line, the earlier file kept) if it cannot be."""
        try:
            with self._lock:
                self._close()
        except Exception as exc:  # noqa: BLE001 - the last buffers did not fit (ENOSPC, EFBIG, EIO)
            self.file.discard()
            raise WorkFailed(self.failed(exc)) from None
        self.file.commit()

    def abort(self) -> None:
        """Close the file after a failure, quietly; an earlier file is left as it was."""
        with contextlib.suppress(Exception), self._lock:
            self._close()
        self.file.discard()

    def _write(self, msg: Any) -> None:
        raise NotImplementedError

    def _sync(self) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError


class McapFrameWriter(_LogWriter):
    """The frames as JSON, one channel per message, through the one MCAP logger."""

    def __init__(self, path: Path, decode: Any = None, sync_s: float = LOG_SYNC_S) -> None:
        from av4ev_cli.log.mcap_log import McapLog

        super().__init__(path)
        self._log = McapLog(self.file.name, profile="av4ev-can", sync_s=sync_s)
        self._decode = decode  # BusSpec or None
        self._names = {fid: s.name for fid, s in decode.by_id.items()} if decode is not None else {}

    def _write(self, msg: Any) -> None:
        data = bytes(msg.data)
        fid = int(msg.arbitration_id)
        err = bool(msg.is_error_frame)
        signals = None if err or self._decode is None else self._decode.decode(fid, data)
        known = fid in self._names and not err
        topic = frame_topic(self._names.get(fid) if known else None, fid, err)
        self._log.write(topic, {"id": fid, "extended": bool(msg.is_extended_id), "dlc": len(data), "data": data.hex(),
                                "error_frame": err, "signals": signals, "malformed": known and signals is None},
                        log_time_ns=int(msg.timestamp * 1e9), schema_name="av4ev.CanFrame", schema=FRAME_SCHEMA)

    def _sync(self) -> None:
        self._log.maybe_sync()

    def _close(self) -> None:
        self._log.close()


class CanLogWriter(_LogWriter):
    """One python-can writer chosen by suffix, synced to disk every ``sync_s`` (at each drawing tick after that)."""

    def __init__(self, path: Path, sync_s: float = LOG_SYNC_S) -> None:
        import can

        super().__init__(path)
        try:
            self._w = can.Logger(str(self.file.name))
        except Exception as exc:
            self.file.discard()
            raise WorkFailed(f"cannot write {path}: {one_line(exc)}") from None
        self._sync_s = sync_s
        self._last = time.monotonic()

    def _write(self, msg: Any) -> None:
        self._w.on_message_received(msg)

    def _sync(self) -> None:
        now = time.monotonic()
        if now - self._last < self._sync_s:
            return
        self._last = now
        w = self._w
        flush = getattr(w, "_flush", None)  # BLF: compress the pending container and write it
        try:
            if callable(flush):
                flush()
            f = getattr(w, "file", None)
            if f is not None:
                f.flush()
                os.fsync(f.fileno())
        except (OSError, ValueError):
            pass

    def _close(self) -> None:
        self._w.stop()


def open_writer(path: Path | str, decode: Any = None, where: str = "log",
                sync_s: float = LOG_SYNC_S) -> McapFrameWriter | CanLogWriter:
    """A writer for ``path`` by its suffix (the caller has run files.check_output on it)."""
    p = Path(path)
    suffix = check_suffix(p, WRITE_SUFFIXES, f"{where} {p}")
    return McapFrameWriter(p, decode, sync_s) if suffix == ".mcap" else CanLogWriter(p, sync_s)


def parse_frame_id(text: str, where: str, names: dict[str, int] | None = None) -> int:
    """An 11-bit frame ID from ``0x101``, ``257`` or a message name in ``names``."""
    t = text.strip()
    if names and t in names:
        return names[t]
    try:
        fid = int(t, 0)
    except ValueError:
        known = f" or a message name ({', '.join(sorted(names))})" if names else ""
        raise InputError(f"expected a frame ID like 0x101{known}, got {text!r}", where) from None
    if not 0 <= fid <= 0x7FF:
        raise InputError(f"expected an 11-bit frame ID (0x000-0x7FF), got {text!r}", where)
    return fid


def close_bus(bus: Any) -> None:
    """Shut a bus down; a device that is already gone (its close command fails) is not an error."""
    with contextlib.suppress(Exception):
        bus.shutdown()
