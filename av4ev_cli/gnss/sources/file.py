"""A captured NMEA stream replayed from a file, as fast as possible or at receiver speed."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from av4ev_cli.files import read_input_bytes
from av4ev_cli.gnss.sources.base import CHUNK_BYTES, Item, Source, paced

if TYPE_CHECKING:
    from av4ev_cli.gnss.nmea import NmeaStreamParser

MAX_NMEA_FILE_BYTES = 1 << 30  # 1 GiB: hours of 20 Hz NMEA mixed with binary


def nmea_file(path: Path, parser: NmeaStreamParser | None = None, realtime: bool = False) -> Source:
    """The fixes of a capture (any bytes: binary and comments are skipped).

    The file is read whole here, so a file that cannot be read fails before the recording starts.
    """
    data = read_input_bytes(path, "an NMEA capture", MAX_NMEA_FILE_BYTES)
    from av4ev_cli.gnss.nmea import NmeaStreamParser  # pynmea2 when a source opens

    nmea = parser if parser is not None else NmeaStreamParser()

    def gen() -> Iterator[Item]:
        for i in range(0, len(data), CHUNK_BYTES):
            yield from nmea.feed(data[i:i + CHUNK_BYTES])
        yield from nmea.flush()

    return Source(f"nmea-file {path}", paced(gen(), realtime), nmea)
