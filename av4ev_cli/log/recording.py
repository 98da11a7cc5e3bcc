"""The one reader interface of recorded data: av4ev's MCAP logs and other MCAP files
(:mod:`.mcap_recording`), and rosbag2 recordings in either storage (:mod:`.rosbag_recording`).

    with open_recording(path, "bag") as rec:              # InputError (one line) if it cannot be read
        gnss = choose(rec, "gnss", overrides)             # the topic of a role (--topic ROLE=/name, else defaults)
        for m in rec.messages([gnss.name]):               # log-time order (file order for an MCAP cut short)
            msg = m.decode()                              # protobuf, JSON or CDR: by the recording's encoding

A topic has a name, a type (``sensor_msgs/msg/NavSatFix``, ``foxglove.LocationFix``), an encoding (``cdr``,
``protobuf``, ``json``) and a count. The roles (:data:`ROLES`) name what a command reads: ``gnss``,
``heading``, ``imu``, ``camera``, ``pose``, ``feedback``, ``command``, each with the original AV4EV stack's
topic names as defaults (then av4ev's own) and the types it reads.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from av4ev_cli.errors import InputError
from av4ev_cli.log.recording_types import FOXGLOVE, ROS2, Message, Recording, TopicInfo

__all__ = ["FOXGLOVE", "ROLES", "ROS2", "Message", "Recording", "Role", "TopicInfo", "choose", "choose_all",
           "open_recording", "parse_topics"]



def is_rosbag2(path: Path) -> bool:
    """A rosbag2 recording: a folder (its ``metadata.yaml``) or a bare SQLite ``.db3`` file."""
    return path.is_dir() or path.suffix.lower() == ".db3"


def open_recording(path: Path | str, where: str, prefix: str = "",
                   not_mcap: str = "not an MCAP file (bad magic)") -> Recording:
    """The recording at ``path``: a rosbag2 folder or ``.db3`` through rosbags, any other file as MCAP.

    A rosbag2 folder of one MCAP file that rosbags refuses (the recorder was killed: no footer, no summary) is
    read as that MCAP file, up to the damage, as av4ev's own logs are.

    InputError(``prefix`` + what is wrong, ``where``), one line: not found, unreadable, not MCAP (``not_mcap``),
    a folder without ``metadata.yaml``, a damaged ``.db3``.
    """
    from av4ev_cli.log.mcap_recording import McapRecording

    p = Path(path)
    if is_rosbag2(p) and p.exists():
        from av4ev_cli.log.rosbag_recording import RosbagRecording

        try:
            return RosbagRecording.open(p, where, prefix)
        except InputError:
            cut = cut_mcap_of(p)
            if cut is None:
                raise
        rec = McapRecording.open(cut, where, prefix, not_mcap)
        rec.format = "rosbag2 (mcap, cut short)"
        return rec
    return McapRecording.open(p, where, prefix, not_mcap)


def cut_mcap_of(folder: Path) -> Path | None:
    """The one MCAP file of a rosbag2 folder whose file has no footer (written by a recorder that was killed),
    else None."""
    from av4ev_cli.log.mcap_read import MAGIC

    files = sorted(folder.glob("*.mcap")) if folder.is_dir() and (folder / "metadata.yaml").is_file() else []
    if len(files) != 1:
        return None
    try:
        with open(files[0], "rb") as f:
            head = f.read(8)
            f.seek(-8, 2)
            tail = f.read(8)
    except OSError:
        return None
    return files[0] if head.startswith(MAGIC) and not tail.startswith(MAGIC) else None


# --- roles: which topic a command reads ---------------------------------------------------------------------
@dataclass(frozen=True)
class Role:
    """What a command reads: the topic names tried in order and the types accepted.

    ``labels``: how an error names what is missing, per family (the first for the others). ``many``: every
    topic of an accepted type is read when no default name is present (camera frames), else one is chosen.
    """

    name: str
    defaults: tuple[str, ...]
    types: tuple[str, ...]
    labels: tuple[str, ...]
    many: bool = False

    def label(self, family: str) -> str:
        return self.labels[1] if family == FOXGLOVE and len(self.labels) > 1 else self.labels[0]


NAVSATFIX = "sensor_msgs/msg/NavSatFix"
IMAGE, COMPRESSED_IMAGE = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"
POSE_COV = "geometry_msgs/msg/PoseWithCovarianceStamped"
ROLES: dict[str, Role] = {r.name: r for r in (
    Role("gnss", ("/navsatfix", "/navsatfix/use", "/gnss/fix"),
         (NAVSATFIX, "foxglove.LocationFix", "foxglove_msgs/msg/LocationFix"), ("NavSatFix/LocationFix",)),
    Role("heading", ("/atteuler",), ("septentrio_gnss_driver/msg/AttEuler",), ("AttEuler",)),
    Role("imu", ("/imu/data", "/imu/use"), ("sensor_msgs/msg/Imu",), ("Imu",)),
    Role("camera", ("/color/image", "/color/image/compressed", "/camera/image/compressed"),
         (IMAGE, COMPRESSED_IMAGE, "foxglove.CompressedImage"),
         ("sensor_msgs/msg/Image or CompressedImage", "foxglove.CompressedImage"), many=True),
    Role("pose", ("/gnss_ekf", "/gnss_local", "/odometry/filtered", "/ekf/pose"),
         (POSE_COV, "nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped", "foxglove.PoseInFrame"),
         ("PoseWithCovarianceStamped/Odometry",)),
    Role("feedback", ("/drive_info_from_nucleo",), ("ackermann_msgs/msg/AckermannDriveStamped",),
         ("AckermannDriveStamped",)),
    Role("command", ("/effective_command_to_nucleo",), ("ackermann_msgs/msg/AckermannDriveStamped",),
         ("AckermannDriveStamped",)),
)}


def parse_topics(values: Sequence[str], plain_role: str | None, allowed: Sequence[str]) -> dict[str, str]:
    """``--topic`` values -> {role: topic}: ``ROLE=/name``, or ``/name`` alone for ``plain_role``.

    InputError (``topic``): an unknown role or one the command does not read, a role given twice, a bad name.
    """
    out: dict[str, str] = {}
    for value in values:
        role, sep, name = value.partition("=")
        if not sep:
            role, name = plain_role or "", value
            if plain_role is None:
                raise InputError(f"expected ROLE=/name (roles: {', '.join(allowed)}), got {value!r}", "topic")
        role, name = role.strip(), name.strip()
        if role not in ROLES:
            raise InputError(f"unknown role {role!r} in {value!r}; roles: {', '.join(ROLES)}", "topic")
        if role not in allowed:
            raise InputError(f"this command reads {', '.join(allowed)}, not {role}", "topic")
        if not name or any(c.isspace() for c in name):
            raise InputError(f"expected a topic name after {role}=, got {name!r}", "topic")
        if role in out:
            raise InputError(f"{role} given twice ({out[role]}, {name})", "topic")
        out[role] = name
    return out


def _refuse(rec: Recording, role: Role, name: str, overridden: bool) -> InputError:
    """Why the topic ``name`` (present, or asked for with --topic) cannot serve ``role``."""
    label, where = role.label(rec.family), "topic" if overridden else rec.where
    info = rec.topics.get(name)
    if info is None:
        return InputError(f"no {label} messages on topic {name} in {rec.path}; topics: {rec.listing()}", where)
    accepted = " or ".join(role.types)
    if info.type in role.types:
        return InputError(f"no {label} messages on topic {name} in {rec.path}: its type {info.type} is unknown "
                          f"(not a standard ROS 2 type, and the recording carries no definition of it)", where)
    if not rec.knows(info.type, info.encoding):
        return InputError(f"no {label} messages on topic {name} in {rec.path}: it is {info.type}, a type av4ev "
                          f"does not know ({role.name} reads {accepted})", where)
    return InputError(f"no {label} messages on topic {name} in {rec.path}: it is {info.type} ({role.name} reads "
                      f"{accepted})", where)


def _usable(rec: Recording, role: Role, info: TopicInfo) -> bool:
    return info.type in role.types and rec.knows(info.type, info.encoding)


def choose_all(rec: Recording, role_name: str, overrides: dict[str, str] | None = None,
               required: bool = True) -> list[TopicInfo]:
    """The topics ``role_name`` reads in ``rec``: the ``--topic`` override; else the first default name present
    with an accepted type; else every topic of an accepted type if the role reads many, the only one if not.

    InputError, one line: an override that is missing or of another type (``topic``), several candidates for a
    role that reads one (``topic``), none at all when ``required`` (the recording's ``where``: its topics
    and the role). Not required and absent: [].
    """
    role = ROLES[role_name]
    name = (overrides or {}).get(role_name)
    if name is not None:
        info = rec.topics.get(name)
        if info is None or not _usable(rec, role, info):
            raise _refuse(rec, role, name, overridden=True)
        return [info]
    for default in role.defaults:
        info = rec.topics.get(default)
        if info is not None and _usable(rec, role, info):
            return [info]
    found = [t for _, t in sorted(rec.topics.items()) if _usable(rec, role, t)]
    if len(found) > 1 and not role.many:
        raise InputError(f"{rec.path} has several {role.name} topics ({', '.join(t.name for t in found)}): choose "
                         f"one with --topic {role.name}=NAME", "topic")
    if found or not required:
        return found
    present = next((d for d in role.defaults if d in rec.topics), None)
    if present is not None:
        raise _refuse(rec, role, present, overridden=False)
    raise InputError(f"{rec.path} has no {role.name} topic ({' or '.join(role.types)}, e.g. {role.defaults[0]}; "
                     f"or give --topic {role.name}=NAME); topics: {rec.listing()}", rec.where)


def choose(rec: Recording, role_name: str, overrides: dict[str, str] | None = None,
           required: bool = True) -> TopicInfo | None:
    """The one topic of :func:`choose_all` (the first for a role that reads many), None if absent and optional."""
    found = choose_all(rec, role_name, overrides, required)
    return found[0] if found else None
