"""The NMEA stream parser on the real captures and on crafted streams."""

import datetime as dt
from pathlib import Path

import pytest

from av4ev_cli.gnss.fix import FixQuality
from av4ev_cli.gnss.nmea import NmeaStreamParser, parse_bytes
from av4ev_cli.gnss.nmea_write import epoch, gga
from av4ev_cli.gnss.receiver_model import loop_stream

T = dt.datetime(2024, 6, 1, 12, 0, 0, tzinfo=dt.UTC)


def _capture(shared_data: Path, name: str) -> bytes:
    return (shared_data / "nmea" / name).read_bytes()


def test_zed_f9p_mixed_ubx(shared_data):
    fixes, st = parse_bytes(_capture(shared_data, "ublox-zed-f9p_hpg1.11.log"))
    assert st.used["GGA"] == 655 and len(fixes) == 655
    assert all(f.quality is FixQuality.GPS and f.has_position for f in fixes)
    assert st.skipped_bytes > 1_000_000  # the UBX binary
    assert all(-45.88 < f.lat_deg < -45.87 and 170.49 < f.lon_deg < 170.51 for f in fixes)
    assert all(f.sats == 12 for f in fixes)
    assert fixes[0].utc.startswith("2019-04-12T") and fixes[0].speed_mps is not None


def test_zed_f9p_any_chunking_gives_the_same_fixes(shared_data):
    data = _capture(shared_data, "ublox-zed-f9p_hpg1.11.log")[:60_000]
    whole, _ = parse_bytes(data, chunk_bytes=len(data))
    for size in (1, 7, 333):
        assert parse_bytes(data, chunk_bytes=size)[0] == whole
    assert len(whole) > 20


def test_telit_empty_sentences_never_become_zero(shared_data):
    fixes, st = parse_bytes(_capture(shared_data, "telit-he910.log"))
    empty = [f for f in fixes if not f.has_position]
    assert len(empty) == 37 and all(f.lat_deg is None and f.quality is FixQuality.NONE for f in empty)
    good = [f for f in fixes if f.has_position]
    assert len(good) == 187 and all(abs(f.lat_deg - 50.84) < 0.01 and abs(f.lon_deg - 4.347) < 0.01 for f in good)


def test_skytraq_dgps_with_gst_sigma(shared_data):
    fixes, st = parse_bytes(_capture(shared_data, "skytraq-dgps.log"))
    assert len(fixes) == 96 and st.used["GST"] == 96
    assert all(f.quality is FixQuality.DGPS for f in fixes)
    assert all(f.sigma_m is not None and 0 < f.sigma_m < 5 for f in fixes)
    assert fixes[0].sigma_m == pytest.approx((0.4 ** 2 + 0.6 ** 2) ** 0.5)


@pytest.mark.parametrize("name", ["bundg_zeus_9.log", "haicom-305N.log"])
def test_other_captures_many_talkers(shared_data, name):
    fixes, st = parse_bytes(_capture(shared_data, name))
    assert len(fixes) > 50 and st.other > 100 and st.comments >= 8
    assert st.bad_checksum == 0 and st.unparsable == 0


def test_bad_checksum_and_noise_skipped():
    good = gga(T, 40.0, -86.0, 180.0, FixQuality.RTK_FIXED)
    bad = good[:-2] + ("00" if good[-2:] != "00" else "11")
    data = f"# comment\r\n# see $GPGGA\r\n{bad}\r\n\x00\xff\xb5b{good}\r\n".encode("latin-1")
    fixes, st = parse_bytes(data)
    assert st.bad_checksum == 1 and st.comments == 1 and len(fixes) == 1
    assert fixes[0].quality is FixQuality.RTK_FIXED and fixes[0].lat_deg == pytest.approx(40.0)


def test_huge_line_is_dropped_without_growing():
    p = NmeaStreamParser()
    for _ in range(100):
        assert list(p.feed(b"A" * 10_000)) == []
    assert len(p._buf) < 1000
    out = list(p.feed(b"\n" + epoch(T, 1.0, 2.0, 3.0, FixQuality.GPS))) + list(p.flush())
    assert len(out) == 1 and out[0].lon_deg == pytest.approx(2.0)


def test_epoch_merges_gga_rmc_gst():
    data = epoch(T, 40.5, -86.5, 170.0, FixQuality.RTK_FLOAT, speed_mps=3.5, course_deg=90.0, sigma_m=0.2)
    (fix,), _ = parse_bytes(data)
    assert fix.quality is FixQuality.RTK_FLOAT and fix.speed_mps == pytest.approx(3.5, abs=1e-3)
    assert fix.course_deg == pytest.approx(90.0) and fix.sigma_m == pytest.approx(0.2, abs=2e-3)
    assert fix.sats == 12 and fix.hdop == pytest.approx(0.7) and fix.alt_m == pytest.approx(170.0)


def test_empty_gga_has_no_position():
    (fix,), _ = parse_bytes((gga(T, None, None, 0.0, FixQuality.NONE) + "\r\n").encode())
    assert fix.lat_deg is None and fix.lon_deg is None and not fix.has_position


def test_midnight_rollover_keeps_time_monotonic():
    late = dt.datetime(2024, 6, 1, 23, 59, 59, tzinfo=dt.UTC)
    data = b"".join(epoch(late + dt.timedelta(seconds=i), 1.0, 1.0, 0.0, FixQuality.GPS) for i in range(3))
    fixes, _ = parse_bytes(data)
    assert [round(f.time_s - fixes[0].time_s) for f in fixes] == [0, 1, 2]


def test_loop_stream_parses_every_epoch():
    fixes, st = parse_bytes(loop_stream(laps=0.5))
    assert len(fixes) == st.used["GGA"] and st.bad_checksum == 0 and len(fixes) > 50


@pytest.mark.parametrize("lat,lon", [(39.99999999999998, -86.0), (40.0, -86.99999999999997), (-0.0, 0.0),
                                     (-33.999999999999, 151.0000000000001)])
def test_written_positions_never_have_60_minutes(lat, lon):
    fixes, _ = parse_bytes(epoch(T, lat, lon, 10.0, FixQuality.RTK_FIXED))
    assert len(fixes) == 1 and fixes[0].lat_deg == pytest.approx(lat, abs=1e-9)
    assert fixes[0].lon_deg == pytest.approx(lon, abs=1e-9)


def test_gnss_sensor_keeps_its_noise_state_between_calls():
    import numpy as np

    from av4ev_cli.geo import Origin, geodetic_to_local
    from av4ev_cli.gnss.receiver_model import GnssSensor

    origin = Origin(40.4377, -86.9444, 180.0)
    t = np.arange(400) / 10.0
    x, y = 2.0 * t, np.zeros_like(t)
    whole = list(GnssSensor(origin, seed=3).epochs(t, x, y, speed_mps=2.0, course_deg=90.0))
    one_by_one = GnssSensor(origin, seed=3)  # as a simulation loop calls it, one epoch per step
    steps = [e for i in range(len(t)) for e in one_by_one.epochs(t[i:i + 1], x[i:i + 1], y[i:i + 1],
                                                                  speed_mps=2.0, course_deg=90.0)]
    assert steps == whole
    fixes, st = parse_bytes(b"".join(e for _, e in whole))
    assert len(fixes) == 400 and st.bad_checksum == 0 and all(f.quality is FixQuality.RTK_FIXED for f in fixes)
    ex, ey, _ = geodetic_to_local(np.array([f.lat_deg for f in fixes]), np.array([f.lon_deg for f in fixes]),
                                  np.array([f.alt_m for f in fixes]), origin)
    err = np.hypot(ex - x, ey - y)
    assert 0.002 < np.median(err) < 0.05 and err.max() < 0.2  # centimetre RTK noise, nothing wild
