"""The types of the one reader interface (:mod:`.recording`): a recording, its topics and messages. Its own
module so the readers (:mod:`.mcap_recording`, :mod:`.rosbag_recording`) and :mod:`.recording`, which opens
them, import it without a cycle."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROS2, FOXGLOVE = "ros2", "foxglove"  # the families of recordings: what their messages are (CDR ROS 2 or not)
MAX_LISTED = 12  # topics named in one error line


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a recording; ``count`` None when it is not known without reading (an MCAP cut short)."""

    name: str
    type: str
    encoding: str
    count: int | None = None


@dataclass(slots=True)
class Message:
    """One recorded message: its topic and type, log (receive) time in ns since the Unix epoch, the bytes."""

    topic: str
    type: str
    log_time_ns: int
    data: bytes | memoryview
    decoder: Callable[[Any], Any]

    def decode(self) -> Any:
        """The message: a rosbags dataclass (CDR), a protobuf message or a JSON dict; the decoder's error if bad."""
        return self.decoder(self.data)


@dataclass
class Recording:
    """What every reader offers; subclasses fill ``topics`` when opened.

    ``damage``: why reading stops before the end (an MCAP cut short or with a bad chunk), None if it does not;
    ``indexed``: messages come in log-time order (False: file order, an MCAP without its summary).
    """

    path: Path
    where: str
    format: str = ""  # "MCAP", "rosbag2 (sqlite3)", "rosbag2 (mcap)"
    family: str = FOXGLOVE
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    damage: str | None = None
    indexed: bool = True

    def messages(self, topics: Iterable[str]) -> Iterator[Message]:
        raise NotImplementedError

    def metadata(self, name: str) -> dict[str, str] | None:
        """A metadata record of the file (``av4ev`` in a drive log and its export), None if it has none."""
        return None

    def time_span_ns(self) -> tuple[int, int] | None:
        """(first, last) log time of the messages, None without messages (or when not known without reading)."""
        return None

    def knows(self, msgtype: str, encoding: str) -> bool:
        """Messages of this type and encoding can be decoded."""
        return True

    def close(self) -> None:
        pass

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def listing(self) -> str:
        """``/a (type), /b (type), ...`` for an error line (at most :data:`MAX_LISTED` topics)."""
        names = sorted(self.topics)
        shown = ", ".join(f"{n} ({self.topics[n].type})" for n in names[:MAX_LISTED])
        more = f" and {len(names) - MAX_LISTED} more" if len(names) > MAX_LISTED else ""
        return (shown + more) or "none"
