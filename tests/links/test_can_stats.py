"""Monitor counters: rates, staleness, malformed and unknown frames, error classes, bus load, the check."""

from __future__ import annotations

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from av4ev_cli.links.can_stats import BusStats, error_classes, frame_bits, health_check, worst_case_bits
from av4ev_cli.links.dbc import load_dbc

SPEC = load_dbc()


def msg(t, fid, data=bytes(4), **kw):
    return can.Message(timestamp=t, arbitration_id=fid, is_extended_id=kw.pop("ext", False), data=data, **kw)


def healthy(seconds=2.0, skip=(), slow=None):
    out = []
    for fid, hz in ((0x100, 20), (0x101, 5), (0x102, 5), (0x103, 5), (0x104, 5)):
        if fid in skip:
            continue
        if slow and fid == slow[0]:
            hz = slow[1]
        n = int(seconds * hz)
        out += [msg(100.0 + i / hz + fid * 1e-4, fid, bytes([55, 0, 0, 1])) for i in range(n + 1)]
    return sorted(out, key=lambda m: m.timestamp)


def test_bit_lengths():
    assert frame_bits(4) == 79 and frame_bits(8) == 111 and frame_bits(0) == 47
    assert worst_case_bits(4) == 95
    assert frame_bits(4, extended=True) == 99


def test_rates_jitter_load_and_a_passing_check():
    st = BusStats(SPEC, 50000)
    st.count_many(healthy())
    snap = st.snapshot()
    rows = {r.id: r for r in snap.rows}
    assert rows[0x100].rate_hz == pytest.approx(20.0, rel=0.01)
    assert rows[0x101].rate_hz == pytest.approx(5.0, rel=0.01)
    assert rows[0x101].jitter_ms == pytest.approx(0.0, abs=0.01)
    assert rows[0x100].last == {"SteerCmd": 0, "BrakeCmd": 0, "ThrottleCmd": 0, "Direction": 1}
    assert not any(r.stale for r in snap.rows)
    # 40 frames/s of 79 bits = 3160 bit/s of 50000
    assert snap.bus_load_pct == pytest.approx(100 * 40 * 79 / 50000, rel=0.08)  # 85 frames in 2 s: edge effect
    assert health_check(snap, SPEC).ok


def test_silent_and_slow_nodes_fail_the_check_by_name():
    st = BusStats(SPEC, 50000)
    st.count_many(healthy(skip=(0x102,), slow=(0x103, 2.0)))
    res = health_check(st.snapshot(), SPEC)
    assert not res.ok
    text = "\n".join(res.problems)
    assert "EBS: 0x102 EBS_Feedback silent" in text
    assert "SBWS_RW: 0x103" in text and "2.0 Hz" in text
    assert len(res.problems) == 2


def test_stale_after_three_periods():
    st = BusStats(SPEC, 50000)
    st.count_many(healthy())
    t_last = st.last_time
    assert not {r.id: r for r in st.snapshot(t_last + 0.55).rows}[0x101].stale  # < 3 x 0.2 s
    snap = st.snapshot(t_last + 0.65)
    rows = {r.id: r for r in snap.rows}
    assert rows[0x101].stale and rows[0x100].stale
    assert not health_check(snap, SPEC).ok


def test_malformed_unknown_and_error_frames_are_counted_never_dropped():
    st = BusStats(SPEC, 50000)
    frames = [msg(1.0, 0x101, bytes([20, 0, 0, 0])), msg(1.1, 0x101, b""), msg(1.2, 0x101, bytes(range(8))),
              msg(1.3, 0x555, bytes([1, 2, 3])), msg(1.4, 0x1ABCDE, bytes(2), ext=True),
              can.Message(timestamp=1.5, is_error_frame=True, arbitration_id=0x20, dlc=8, data=bytes(8)),
              can.Message(timestamp=1.6, is_error_frame=True, arbitration_id=0x04, dlc=8, data=bytes([0, 0x20] + [0] * 6)),
              can.Message(timestamp=1.7, is_error_frame=True, arbitration_id=0x40 | 0x08, dlc=8, data=bytes(8))]
    for f in frames:
        st.on_message(f)
    snap = st.snapshot()
    rows = {(r.id, r.extended): r for r in snap.rows}
    tb = rows[(0x101, False)]
    assert tb.count == 3 and tb.malformed == 2
    assert tb.last == {"Speed": 2.0}  # the last well-formed frame, never a half-decoded one
    assert tb.raw == bytes(range(8)).hex()
    assert rows[(0x555, False)].raw == "010203" and rows[(0x555, False)].name is None
    assert rows[(0x1ABCDE, True)].count == 1
    assert snap.frames == 5 and snap.malformed == 2
    assert snap.error_frames == {"ack": 1, "error_passive": 1, "bus_off": 1, "protocol": 1}
    j = snap.as_json()
    assert {m["id"] for m in j["messages"]} >= {0x100, 0x101, 0x555}
    assert j["messages"][0]["count"] == 0 and j["messages"][0]["stale"] is True  # 0x100 never heard


def test_error_classes_of_controller_states():
    def e(fid, ctrl=0):
        return can.Message(is_error_frame=True, arbitration_id=fid, dlc=8, data=bytes([0, ctrl] + [0] * 6))
    assert error_classes(e(0x04, 0x10)) == ["error_passive"]
    assert error_classes(e(0x04, 0x04)) == ["error_warning"]
    assert error_classes(e(0)) == ["other"]


def test_reception_errors_are_counted_as_dropped():
    st = BusStats(SPEC, 50000)
    assert st.on_error(ValueError("invalid literal for int() with base 16: 'XYZ'")) is True
    assert st.snapshot().dropped == 1 and st.read_errors


def test_bus_load_counts_each_frame_by_its_own_length():
    st = BusStats(SPEC, 50000)
    frames = [msg(10.0 + i * 0.01, 0x101, bytes(4) if i % 2 else bytes(8)) for i in range(101)]  # 1 s
    frames += [msg(10.0 + i * 0.01 + 0.005, 0x7AB, b"" if i % 2 else bytes(2)) for i in range(100)]  # unknown
    st.count_many(frames)
    snap = st.snapshot(11.0)
    bits = sum(47 + 8 * len(f.data) for f in frames if f.timestamp > 10.0)
    assert snap.bus_load_pct == pytest.approx(100 * bits / 50000, rel=1e-9)
    worst = sum(55 + 10 * len(f.data) for f in frames if f.timestamp > 10.0)
    assert snap.bus_load_worst_pct == pytest.approx(100 * worst / 50000, rel=1e-9)


def test_memory_is_bounded_without_snapshots():
    st = BusStats(SPEC, 1_000_000)
    st.count_many(msg(i * 1e-4, 0x100, bytes(4)) for i in range(250_000))
    assert st.frames == 250_000
    assert len(st._entries[0x100].times) <= 200_001

_frames = st.builds(
    lambda t, fid, ext, data, err: can.Message(timestamp=t, arbitration_id=fid & (0x1FFFFFFF if ext else 0x7FF),
                                               is_extended_id=ext, data=data, is_error_frame=err, check=False),
    st.floats(0, 100), st.integers(0, 0x1FFFFFFF), st.booleans(), st.binary(max_size=8), st.booleans())


@settings(max_examples=200, deadline=None)
@given(st.lists(_frames, max_size=60))
def test_fuzz_any_frames_never_raise(frames):
    st_ = BusStats(SPEC, 50000)
    for f in sorted(frames, key=lambda m: m.timestamp):
        st_.on_message(f)
    snap = st_.snapshot()
    assert snap.frames == sum(1 for f in frames if not f.is_error_frame)
    assert snap.as_json()["frames"] == snap.frames
    health_check(snap, SPEC)
