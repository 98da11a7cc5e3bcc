"""The ROS 2 message types av4ev reads and writes, without a ROS install: rosbags' definitions of the standard
types (ROS 2 Humble, the original stack's distribution) and the two non-standard ones the original stack
records, registered from their ``.msg`` text.

The field lists of the non-standard types are written here from their published definitions:

* ``septentrio_gnss_driver/msg/AttEuler`` and its ``BlockHeader``: the Septentrio driver's ROS 2 messages
  (septentrio-gnss/septentrio_gnss_driver, ``msg/AttEuler.msg``, ``msg/BlockHeader.msg``); heading, pitch and
  roll in degrees, heading clockwise from true north, the receiver's do-not-use value -2e10 when it has none;
* ``ackermann_msgs/msg/AckermannDriveStamped`` and ``AckermannDrive``: ros-drivers/ackermann_msgs (``msg/``),
  float32 fields; the original stack puts the MCS's steering-shaft angle (rad, left +) in ``steering_angle``
  and the speed (m/s) in ``speed``.

A recording may carry its own definitions (MCAP schemas, rosbag2 SQLite bags from Iron on): :class:`CdrTypes`
decodes each type by the recording's definition when it has one, else by these.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any

ATT_EULER = "septentrio_gnss_driver/msg/AttEuler"
ACKERMANN_STAMPED = "ackermann_msgs/msg/AckermannDriveStamped"
SEPARATOR = "=" * 80  # between a definition and each of its dependencies (rosbag2 and the MCAP ros2msg schema)

NON_STANDARD_MSG: dict[str, str] = {
    "septentrio_gnss_driver/msg/BlockHeader": (
        "uint8 sync_1\nuint8 sync_2\nuint16 crc\nuint16 id\nuint8 revision\nuint16 length\n"
        "uint32 tow\nuint16 wnc\n"),
    ATT_EULER: (
        "std_msgs/Header header\nseptentrio_gnss_driver/BlockHeader block_header\n"
        "uint8 nr_sv\nuint8 error\nuint16 mode\nfloat32 heading\nfloat32 pitch\nfloat32 roll\n"
        "float32 pitch_dot\nfloat32 roll_dot\nfloat32 heading_dot\n"),
    "ackermann_msgs/msg/AckermannDrive": (
        "float32 steering_angle\nfloat32 steering_angle_velocity\nfloat32 speed\nfloat32 acceleration\n"
        "float32 jerk\n"),
    ACKERMANN_STAMPED: "std_msgs/Header header\nackermann_msgs/AckermannDrive drive\n",
}


@functools.cache
def typestore() -> Any:
    """rosbags' typestore of ROS 2 Humble with the non-standard types registered (built once)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in NON_STANDARD_MSG.items():
        store.register(get_types_from_msg(text, name))
    return store


def known(msgtype: str) -> bool:
    """The type is a standard one (Humble) or one of the non-standard types above."""
    return msgtype in typestore().fielddefs


@functools.cache
def definition(msgtype: str) -> str:
    """The ``ros2msg`` text of a known type with its dependencies, each after a separator line and
    ``MSG: pkg/Type`` (as rosbag2 writes it into a bag and the MCAP ros2 profile wants it)."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return str(text)


def message_class(msgtype: str) -> Any:
    """The class of a known type (rosbags dataclass: build a message to serialise)."""
    return typestore().types[msgtype]


def serialize(message: Any, msgtype: str) -> bytes:
    """``message`` as CDR bytes (little-endian, with its 4-byte encapsulation header)."""
    return bytes(typestore().serialize_cdr(message, msgtype))


def _types_of(encoding: str, name: str, text: str) -> dict[str, Any]:
    """The parse trees of one definition: ``ros2msg`` (with its ``MSG:`` dependencies) or ``ros2idl``."""
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    if encoding == "ros2idl":
        out: dict[str, Any] = {}
        sep = SEPARATOR + "\n"
        parts = text.split(sep)[1:] if text.startswith(sep + "IDL: ") else [text]
        for part in parts:
            out.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ") else part))
        return out
    return dict(get_types_from_msg(text, name))


class CdrTypes:
    """The CDR decoders of one recording: each type by the recording's own definition, else by :func:`typestore`.

    ``definitions``: type name -> (``ros2msg`` or ``ros2idl``, text) as the recording carries them (empty
    text: none). :attr:`unknown` holds the types neither gives, with why.
    """

    def __init__(self, types: Mapping[str, tuple[str, str]]) -> None:
        from rosbags.typesys import Stores, get_typestore

        parsed: dict[str, Any] = {}
        self.unknown: dict[str, str] = {}
        for name, (encoding, text) in types.items():
            if text.strip():
                try:
                    parsed.update(_types_of(encoding, name, text))
                    continue
                except Exception as exc:  # noqa: BLE001 - rosbags' parser raises its own errors
                    self.unknown[name] = f"its definition in the recording does not parse ({type(exc).__name__})"
                    continue
            if known(name):
                parsed.update(_types_of("ros2msg", name, definition(name)))
            else:
                self.unknown[name] = "not a standard ROS 2 type, and the recording carries no definition of it"
        self.store = get_typestore(Stores.EMPTY)
        self.store.register(parsed)

    def knows(self, msgtype: str) -> bool:
        return msgtype in self.store.fielddefs

    def decoder(self, msgtype: str) -> Callable[[bytes | memoryview], Any]:
        """A function CDR bytes -> the message (a rosbags dataclass); KeyError for an unknown type."""
        if not self.knows(msgtype):
            raise KeyError(msgtype)
        deserialize = self.store.deserialize_cdr
        return lambda data: deserialize(data, msgtype)
