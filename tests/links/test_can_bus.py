"""Opening buses, bit timing, and logs written and read back in every supported format."""

from __future__ import annotations

import can
import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.links.can_bus import bit_timing, open_bus, open_writer
from av4ev_cli.links.can_logs import READ_SUFFIXES, ReplayStats, read_log
from av4ev_cli.links.dbc import load_dbc


def _frames(n: int = 40) -> list[can.Message]:
    out = []
    for i in range(n):
        fid = 0x100 + i % 5
        out.append(can.Message(timestamp=1000.0 + i * 0.01, arbitration_id=fid, is_extended_id=False,
                               data=bytes([i % 111, 0, 0, 0])))
    out.append(can.Message(timestamp=1001.0, arbitration_id=0x7AB, is_extended_id=False, data=bytes(8)))
    out.append(can.Message(timestamp=1001.1, arbitration_id=0x101, is_extended_id=False, data=b""))
    return out


def test_firmware_bit_timing():
    t = bit_timing(50000, 60.0)
    assert (t.brp, t.tseg1, t.tseg2, t.sjw, t.sample_point) == (8, 11, 8, 1, 60.0)  # 1 us quanta, 11 + 8
    with pytest.raises(InputError):
        bit_timing(50000, 30.0)


def test_open_bus_errors():
    with pytest.raises(InputError, match="expected one of"):
        open_bus("nonsense", "x")
    with pytest.raises(InputError, match="needs a channel"):
        open_bus("slcan", None)
    with pytest.raises(InputError, match="cannot open"):
        open_bus("slcan", "/nonexistent/tty")
    with pytest.raises(InputError, match="ip link set can0"):
        open_bus("socketcan", "can0", sample_point_pct=60.0)
    bus = open_bus("virtual", "t-open", sample_point_pct=60.0)
    bus.shutdown()


@pytest.mark.parametrize("suffix", READ_SUFFIXES)
def test_write_and_replay_every_format(tmp_path, suffix):
    path = tmp_path / f"log{suffix}"
    w = open_writer(path, load_dbc())
    sent = _frames()
    for m in sent:
        w.on_message_received(m)
    w.stop()
    st = ReplayStats()
    got = list(read_log(path, st))
    assert st.frames == len(sent) and st.stopped is None
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(m.arbitration_id, bytes(m.data)) for m in sent]
    # some formats store times relative to the start: the spacing survives in all of them
    assert got[5].timestamp - got[0].timestamp == pytest.approx(0.05, abs=1e-3)


def test_replay_errors(tmp_path):
    with pytest.raises(InputError, match="unknown log format"):
        list(read_log(tmp_path / "x.txt"))
    with pytest.raises(InputError, match="file not found"):
        list(read_log(tmp_path / "x.asc"))
    bad = tmp_path / "bad.blf"
    bad.write_bytes(b"not a blf file at all" * 10)
    with pytest.raises(InputError):
        list(read_log(bad))


def test_realtime_replay_is_paced(tmp_path):
    import time

    path = tmp_path / "p.log"
    w = open_writer(path)
    for i in range(3):
        w.on_message_received(can.Message(timestamp=5.0 + 0.1 * i, arbitration_id=0x101, data=bytes(4)))
    w.stop()
    t = time.monotonic()
    assert len(list(read_log(path, realtime=True))) == 3
    assert time.monotonic() - t >= 0.18


@pytest.mark.parametrize("suffix", READ_SUFFIXES)
def test_a_killed_logger_leaves_what_it_synced(tmp_path, suffix):
    """What a kill -9 leaves: everything up to the last sync (every 0.5 s in the monitor) is readable."""
    path = tmp_path / f"k{suffix}"
    w = open_writer(path, load_dbc(), sync_s=0.0)
    sent = _frames()
    for m in sent:
        w.on_message_received(m)
    w.sync()
    got = list(read_log(path))  # no stop(): the header of a .blf is never finished
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(m.arbitration_id, bytes(m.data)) for m in sent]
    w.stop()
