"""The kart's CAN database: ``av4ev.dbc`` shipped here, loaded through cantools.

:class:`BusSpec` is what the monitor, the self-test and the emulator need from a DBC: per frame ID
the message name, its sender, its length, its expected rate (``GenMsgCycleTime``) and a decoder.
Decoding and encoding go through cantools only; results are cached by (ID, payload) because
a bus repeats the same few payloads (a feedback byte has 256 values at most).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError

SHIPPED_DBC = Path(__file__).resolve().parent / "av4ev.dbc"
DECODE_CACHE_MAX = 65536
CLASSIC_MAX_BYTES = 8  # the kart's bus is classic CAN (50 kbit/s, the bus load counts classic frames)
MAX_CYCLE_MS = 65535  # GenMsgCycleTime's usual range (INT 0 65535); 0 = not cyclic

# The shipped database's IDs, by role (the firmware's table).
MCS_COMMAND_ID = 0x100
TBWS_FEEDBACK_ID = 0x101
EBS_FEEDBACK_ID = 0x102
SBWS_RW_FEEDBACK_ID = 0x103
SBWS_HW_FEEDBACK_ID = 0x104


@dataclass(frozen=True)
class MessageSpec:
    """One DBC message: ID, name, sender node, length in bytes, expected rate in Hz (None: not cyclic)."""

    frame_id: int
    name: str
    sender: str
    dlc: int
    expected_hz: float | None
    units: dict[str, str]
    message: Any  # cantools.database.can.Message

    @property
    def period_s(self) -> float | None:
        return None if not self.expected_hz else 1.0 / self.expected_hz


class BusSpec:
    """A loaded DBC: messages by ID, decoding with a cache, encoding by name."""

    def __init__(self, db: Any, source: str) -> None:
        self.db = db
        self.source = source
        self.by_id: dict[int, MessageSpec] = {}
        for m in db.messages:
            if m.is_extended_frame:
                continue
            hz = 1000.0 / m.cycle_time if m.cycle_time else None
            self.by_id[m.frame_id] = MessageSpec(
                m.frame_id, m.name, m.senders[0] if m.senders else "", m.length, hz,
                {s.name: s.unit or "" for s in m.signals}, m)
        self.by_name = {s.name: s for s in self.by_id.values()}
        self._cache: dict[tuple[int, bytes], dict[str, float | int | str] | None] = {}

    @property
    def bitrate(self) -> int | None:
        """The ``Baudrate`` attribute of the database, if it has one."""
        try:
            return int(self.db.dbc.attributes["Baudrate"].value)
        except (AttributeError, KeyError, TypeError, ValueError):
            return None

    def senders(self) -> dict[str, list[MessageSpec]]:
        """Cyclic messages by sending node (the nodes ``--check`` expects to hear)."""
        out: dict[str, list[MessageSpec]] = {}
        for spec in self.by_id.values():
            if spec.expected_hz:
                out.setdefault(spec.sender or spec.name, []).append(spec)
        return out

    def decode(self, frame_id: int, data: bytes) -> dict[str, float | int | str] | None:
        """Physical signal values of a frame; None for an unknown ID or a length the DBC does not have.

        A payload that does not fit its message is never half-decoded.
        """
        key = (frame_id, bytes(data))
        try:
            return self._cache[key]
        except KeyError:
            pass
        spec = self.by_id.get(frame_id)
        out: dict[str, float | int | str] | None = None
        if spec is not None and len(data) == spec.dlc:
            try:
                out = dict(spec.message.decode(key[1], decode_choices=False))
            except Exception:  # cantools raises several kinds on odd payloads; an undecodable frame is raw
                out = None
        if len(self._cache) >= DECODE_CACHE_MAX:
            self._cache.clear()
        self._cache[key] = out
        return out

    def encode(self, name_or_id: str | int, signals: Mapping[str, float]) -> bytes:
        """The payload from physical values, unused bits zero as the firmware sends them (cantools; values out of the DBC range raise InputError)."""
        spec = self.by_id.get(name_or_id) if isinstance(name_or_id, int) else self.by_name.get(name_or_id)
        if spec is None:
            raise InputError(f"no such message in {self.source}", str(name_or_id))
        try:
            return bytes(spec.message.encode(signals, padding=False))
        except Exception as exc:  # cantools' EncodeError and friends
            raise InputError(f"cannot encode {signals}: {exc}", spec.name) from None


def load_dbc(path: Path | str | None = None, where: str = "dbc") -> BusSpec:
    """Load a DBC file (default: the shipped av4ev.dbc). InputError with one line if it cannot be read, or if
    it says what no bus does (:func:`check_database`); cantools' own log lines are never printed."""
    import cantools

    from av4ev_cli.links.library_logs import captured

    p = Path(path) if path is not None else SHIPPED_DBC
    label = f"{where} {p}"
    if not p.is_file():
        raise InputError("file not found" if not p.exists() else "is not a file", label)
    try:
        with captured(names=("cantools",)):  # "Overwriting message ...": check_database says it, once
            db = cantools.database.load_file(str(p), database_format="dbc", strict=True)
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read: {exc}", label) from None
    except Exception as exc:  # cantools/textparser raise their own parse errors
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"not a valid DBC file: {first}", label) from None
    check_database(db, label)
    spec = BusSpec(db, str(p))
    if not spec.by_id:
        raise InputError("has no messages with 11-bit IDs", label)
    return spec


def check_database(db: Any, where: str) -> None:
    """InputError unless every 11-bit message has its own ID, a classic CAN length (0-8 bytes) and a cycle time
    of 0 (not cyclic) to :data:`MAX_CYCLE_MS` ms: a DBC that lies would make the monitor expect -20 Hz."""
    names: dict[int, str] = {}
    for m in db.messages:
        if m.is_extended_frame:
            continue
        what = f"message {m.name} (0x{m.frame_id:03X})"
        if m.frame_id in names:
            raise InputError(f"two messages on ID 0x{m.frame_id:03X}: {names[m.frame_id]} and {m.name}; an ID has "
                             "one message", where)
        names[m.frame_id] = m.name
        if not 0 <= m.length <= CLASSIC_MAX_BYTES:
            raise InputError(f"{what} is {m.length} bytes long; a classic CAN frame carries 0 to "
                             f"{CLASSIC_MAX_BYTES}", where)
        cycle = m.cycle_time
        if cycle is not None and not 0 <= cycle <= MAX_CYCLE_MS:
            raise InputError(f"{what} has GenMsgCycleTime {cycle} ms; expected 0 (not cyclic) to "
                             f"{MAX_CYCLE_MS} ms", where)
