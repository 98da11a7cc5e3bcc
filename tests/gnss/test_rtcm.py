"""gnss.rtcm, the project's one RTCM 3 framing, against pyrtcm's own reading of the real captures."""

from __future__ import annotations

import io
from collections import Counter
from pathlib import Path

import pytest
from pyrtcm import RTCMParseError, RTCMReader
from pyrtcm.rtcmhelpers import calc_crc24q
from pyrtcm.rtcmtypes_core import PARSE_NONE

from av4ev_cli.gnss import rtcm

CAPTURES = ["pygpsdata-NTRIP-USCL00CHL0.log", "pygpsdata-RTCM3.log", "pygpsdata-MIXED-RTCM3BADCRC.log",
            "pygpsdata-NTRIP-1300-1302.log", "pygpsdata-NTRIP-4076.log", "pygpsdata-BADHDR.log"]


def capture(shared_data: Path, name: str) -> bytes:
    p = shared_data / "rtcm" / name
    if not p.is_file():
        pytest.skip(f"{p} not found")
    return p.read_bytes()


def reference(data: bytes) -> tuple[list[bytes], int, Counter]:
    """pyrtcm's own view: the good frames (CRC checked by its full parse), the bad-CRC count, and the
    types of the good frames it can decode."""
    good: list[bytes] = []
    bad = 0
    types: Counter = Counter()
    for raw, _ in RTCMReader(io.BytesIO(data), quitonerror=0, parsed=PARSE_NONE):
        try:
            msg = RTCMReader.parse(raw)
        except RTCMParseError:
            bad += 1
            continue
        except Exception:  # noqa: BLE001 - a payload pyrtcm cannot decode (1302) is still a good frame
            good.append(raw)
            continue
        good.append(raw)
        types[msg.identity.split("_")[0]] += 1  # 4076_023: the message number is 4076
    return good, bad, types


class Trickle:
    """A blocking stream that hands out at most ``step`` bytes per read, as a slow serial port would."""

    def __init__(self, data: bytes, step: int) -> None:
        self.data, self.step, self.pos = data, step, 0

    def read(self, n: int) -> bytes:
        out = b""
        while len(out) < n and self.pos < len(self.data):
            take = min(self.step, n - len(out))
            out += self.data[self.pos:self.pos + take]
            self.pos += take
        return out


@pytest.mark.parametrize("name", CAPTURES)
def test_frames_and_counters_match_pyrtcm(shared_data, name):
    data = capture(shared_data, name)
    good, bad, types = reference(data)
    framer = rtcm.RtcmFramer(Trickle(data, 5))
    got = list(framer)
    st = framer.stats
    assert [f.raw for f in got if f.crc_ok] == good
    assert sum(not f.crc_ok for f in got) == bad == st.bad_crc_frames
    assert st.good_frames == len(good) and sum(st.by_type.values()) == len(good)
    assert st.bytes_read == len(data)
    assert st.dropped_bytes == len(data) - sum(map(len, good))  # every byte is in a good frame or dropped
    assert sum(f.skipped for f in got) <= st.dropped_bytes  # the rest: after the last frame
    for k, v in types.items():
        assert st.by_type[k] == v
    if "BADCRC" in name:
        assert bad == 1 and st.dropped_bytes > 0
    if "BADHDR" in name:  # bytes that look like a frame start and are not: all dropped, nothing framed
        assert not got and st.dropped_bytes == len(data)


def test_length_zero_header_is_a_framing_error_and_framing_goes_on(shared_data):
    good, _, _ = reference(capture(shared_data, "pygpsdata-RTCM3.log"))
    heard: list[Exception] = []
    data = b"noise" + good[0] + b"\xd3\x00\x00" + good[1] + b"\xd3\x00\x00" + b"".join(good[2:])
    framer = rtcm.RtcmFramer(io.BytesIO(data), on_error=heard.append)
    got = list(framer)
    assert [f.raw for f in got] == good and all(f.crc_ok for f in got)
    assert framer.stats.framing_errors == 2 == len(heard)
    assert got[0].skipped == 5 and got[1].skipped == 3  # the noise, then the rejected header
    assert framer.stats.dropped_bytes == 5 + 3 + 3


def test_message_types_and_a_bad_crc_frame_keep_their_type(shared_data):
    good, _, _ = reference(capture(shared_data, "pygpsdata-RTCM3.log"))
    damaged = good[0][:-1] + bytes([good[0][-1] ^ 0xFF])
    got = list(rtcm.frames(io.BytesIO(damaged + good[0])))
    assert [(f.msg_type, f.crc_ok) for f in got] == [("1005", False), ("1005", True)]
    assert got[0].skipped == len(damaged) and got[1].skipped == 0


def with_station(frame: bytes, station: int) -> bytes:
    """A 1005 frame with its 12-bit station id (after the 12-bit message number) set, CRC recomputed."""
    b = bytearray(frame[:-3])
    b[4] = (b[4] & 0xF0) | (station >> 8)
    b[5] = station & 0xFF
    return bytes(b) + calc_crc24q(bytes(b)).to_bytes(3, "big")


def test_station_id_from_1005_and_1006(shared_data):
    frames = list(rtcm.frames(io.BytesIO(capture(shared_data, "pygpsdata-NTRIP-USCL00CHL0.log"))))
    ids = {f.msg_type: rtcm.station_id(f) for f in frames if f.msg_type in ("1005", "1006")}
    assert ids == {"1005": 0, "1006": 0}  # that caster's station id is 0
    assert all(rtcm.station_id(f) is None for f in frames if f.msg_type not in ("1005", "1006"))
    base = next(f for f in rtcm.frames(io.BytesIO(capture(shared_data, "pygpsdata-RTCM3.log"))) if f.msg_type == "1005")
    edited = next(rtcm.frames(io.BytesIO(with_station(base.raw, 1234))))
    assert edited.crc_ok and rtcm.station_id(edited) == 1234
    assert rtcm.station_id(rtcm.Frame(base.raw, "1005", False)) is None  # a bad CRC gives no id


def test_one_counter_kept_across_framers_and_copied_for_readers(shared_data):
    """The NTRIP client and the emulated receiver pass their FramingStats in: a reconnect (a new framer) keeps
    counting into it, and a copy is not changed by later counting."""
    import threading
    import time

    good, bad, _ = reference(capture(shared_data, "pygpsdata-MIXED-RTCM3BADCRC.log"))
    data = capture(shared_data, "pygpsdata-MIXED-RTCM3BADCRC.log")
    stats, lock = rtcm.FramingStats(), threading.Lock()
    t0 = time.monotonic()
    list(rtcm.RtcmFramer(io.BytesIO(data), stats=stats, lock=lock))
    first = stats.copy()
    assert first.good_frames == len(good) and first.bad_crc_frames == bad == 1
    assert first.last_frame_mono is not None and first.last_frame_mono >= t0
    list(rtcm.RtcmFramer(io.BytesIO(data), stats=stats, lock=lock))  # the stream came back
    assert stats.good_frames == 2 * len(good) and stats.bad_crc_frames == 2 and stats.bytes_read == 2 * len(data)
    assert sum(stats.by_type.values()) == 2 * len(good)
    assert first.good_frames == len(good) and sum(first.by_type.values()) == len(good)  # the copy stood still


def test_a_chunked_stream_buffers_chunks_and_stops_the_framer(shared_data):
    import threading

    good, _, _ = reference(capture(shared_data, "pygpsdata-RTCM3.log"))
    stop = threading.Event()

    class Chunks(rtcm.ChunkedStream):
        def __init__(self, chunks: list[bytes]) -> None:
            super().__init__(stop)
            self.chunks, self.asked = chunks, 0

        def _chunk(self) -> bytes:
            self.asked += 1
            if not self.chunks:
                stop.set()  # the reader is told to stop: the next read ends the framer
                return b""
            return self.chunks.pop(0)

    whole = b"".join(good[:3])
    stream = Chunks([b"", whole[:7], b"", whole[7:50], whole[50:]])
    framer = rtcm.RtcmFramer(stream)
    assert [framer.read().raw for _ in range(3)] == good[:3]  # type: ignore[union-attr]
    with pytest.raises(rtcm.StreamStopped):
        framer.read()
    assert framer.stats.good_frames == 3 and stream.asked == 6
