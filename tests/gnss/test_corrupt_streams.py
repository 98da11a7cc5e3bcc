"""Hypothesis: corrupt NMEA streams (bad checksums, truncation, random bytes, huge lines) never crash."""

import datetime as dt
import math
import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from av4ev_cli.gnss.fix import FixQuality
from av4ev_cli.gnss.nmea import NmeaStreamParser, parse_bytes
from av4ev_cli.gnss.nmea_write import epoch
from av4ev_cli.gnss.recorder import Recorder, RecorderSettings

T0 = dt.datetime(2024, 6, 1, 12, 0, 0, tzinfo=dt.UTC)
GOOD = [epoch(T0 + dt.timedelta(seconds=i * 0.2), 40.4377 + i * 1e-6, -86.9444, 180.0, FixQuality.RTK_FIXED,
              speed_mps=1.0, sigma_m=0.02) for i in range(40)]
LINES = [ln + b"\r\n" for e in GOOD for ln in e.split(b"\r\n") if ln]
LINES_SET = frozenset(LINES)
GGA_POSITION = {ln: (round(f.lat_deg, 9), round(f.lon_deg, 9))
                for ln in LINES if ln[3:6] == b"GGA" for f in parse_bytes(ln)[0]}


def _mutate(line: bytes, how: int, rnd: random.Random) -> bytes:
    if how == 0:  # bad checksum
        return line[:-4] + b"%02X" % ((int(line[-4:-2], 16) + 1) % 256) + b"\r\n"
    if how == 1:  # truncated
        return line[: rnd.randrange(len(line))]
    if how == 2:  # random bytes inside
        i = rnd.randrange(len(line))
        return line[:i] + bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 20))) + line[i:]
    if how == 3:  # huge line
        return b"$GPGGA," + b"9" * rnd.randrange(300, 20000) + b"\r\n"
    if how == 4:  # a field replaced by garbage, checksum fixed up so pynmea2 sees it
        body = line[1:line.index(b"*")].split(b",")
        body[rnd.randrange(1, len(body))] = rnd.choice([b"", b"-", b"nan", b"inf", b"1e999", b"99999999", b"\xff",
                                                       b"-0", b"N", b"0000.0000"])
        body = b",".join(body)
        cs = 0
        for c in body:
            cs ^= c
        return b"$" + body + b"*%02X\r\n" % cs
    return line


def _check(fixes):
    for f in fixes:
        if f.lat_deg is not None:
            assert f.lon_deg is not None and -90 <= f.lat_deg <= 90 and math.isfinite(f.lat_deg)
            assert not (f.lat_deg == 0.0 and f.lon_deg == 0.0)  # only real positions in this stream


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), hows=st.lists(st.integers(0, 5), min_size=1, max_size=len(LINES)),
       chunk=st.integers(1, 600))
def test_mutated_streams_never_crash(seed, hows, chunk):
    rnd = random.Random(seed)
    data = b"".join(_mutate(line, how, rnd) for line, how in zip(LINES, hows + [5] * len(LINES), strict=False))
    p = NmeaStreamParser()
    rec = Recorder(RecorderSettings(min_fix="gps"))
    fixes = []
    for i in range(0, len(data), chunk):
        fixes.extend(p.feed(data[i:i + chunk]))
    fixes.extend(p.flush())
    _check(fixes)
    for f in fixes:
        assert rec.offer(f) in (None, "no_fix", "below_min_fix", "bad_value", "out_of_order", "jump")
    assert rec.stats.accepted + sum(rec.stats.rejected.values()) == len(fixes)
    rec.finish()
    reason = rec.no_track_reason()
    if len(rec.points) >= 3:
        assert reason is None
    elif rec.stats.accepted == 0:
        assert reason == "no fix passed the gates"
    else:  # a few fixes of a stream moving at 1 m/s: too short a path for three points
        assert reason is not None and ("did not move" in reason or "a track needs 3" in reason)


@settings(max_examples=100, deadline=None)
@given(data=st.binary(max_size=5000), chunk=st.integers(1, 1000))
def test_random_bytes_never_crash(data, chunk):
    p = NmeaStreamParser()
    fixes = []
    for i in range(0, len(data), chunk):
        fixes.extend(p.feed(data[i:i + chunk]))
    fixes.extend(p.flush())
    assert len(fixes) <= data.count(b"$")


@settings(max_examples=60, deadline=None)
@given(lines=st.lists(st.sampled_from(LINES) | st.binary(max_size=100) | st.text(max_size=120).map(str.encode),
                      max_size=80))
def test_interleaved_garbage_keeps_good_sentences(lines):
    p = NmeaStreamParser()
    fixes = list(p.feed(b"\n".join(lines))) + list(p.flush())
    _check(fixes)
    assert p.stats.bad_checksum + p.stats.unparsable + sum(p.stats.used.values()) + p.stats.other == p.stats.sentences
    good = [ln for ln in lines if ln in LINES_SET]
    for kind in (b"GGA", b"RMC", b"GST"):  # every good sentence was parsed...
        assert p.stats.used[kind.decode()] >= sum(ln[3:6] == kind for ln in good)
    positions = {(round(f.lat_deg, 9), round(f.lon_deg, 9)) for f in fixes if f.lat_deg is not None}
    for ln in good:  # ...and every good GGA's position came out as a fix
        if ln[3:6] == b"GGA":
            assert GGA_POSITION[ln] in positions
