"""One altitude datum (above the WGS84 ellipsoid), no made-up altitude in an origin, and the receiver's
own accuracy preferred to an estimate (issue 22, items 5-7): on the real captures of shared/data/nmea,
the receiver model, and the one test gpsd (``_gpsd_server``)."""

from __future__ import annotations

import csv
import io

import pynmea2
import pytest
from _gpsd_server import GpsdServer, gst, line, sky, tpv

from av4ev_cli.errors import ExitStatus
from av4ev_cli.geo import Origin, geodetic_to_local, parse_origin
from av4ev_cli.gnss.fix import SIGMA_ESTIMATE, SIGMA_RECEIVER, FixQuality
from av4ev_cli.gnss.nmea import ellipsoidal_height_m, parse_bytes
from av4ev_cli.gnss.nmea_write import GEOID_SEPARATION_M, epoch
from av4ev_cli.gnss.nmea_write import sky as sky_sentences
from av4ev_cli.gnss.receiver_model import LOOP_START, loop_stream
from av4ev_cli.gnss.recorder import Recorder, RecorderSettings, fixes_csv_text
from av4ev_cli.gnss.sources.gpsd import fix_from_tpv, gst_sigma_m
from av4ev_cli.track import load_track

T0 = 1717243200.0  # 2024-06-01T12:00:00Z


def _capture(shared_data, name: str):
    return parse_bytes((shared_data / "nmea" / name).read_bytes())[0]


# --- item 5: GGA altitude + geoid separation ----------------------------------------------------
@pytest.mark.parametrize("name,msl_m,sep_m", [
    ("skytraq-dgps.log", 1102.537, -20.3),  # $GPGGA,213121.000,...,1102.537,M,-20.300,M,,0000
    ("ublox-zed-f9p_hpg1.11.log", 16.7, 1.8),  # $GNGGA,011903.00,...,16.7,M,1.8,M,,
    ("bundg_zeus_9.log", -4.0, 46.8),  # $GPGGA,094736,...,-4,M,46.8,M,,
])
def test_real_captures_give_heights_above_the_ellipsoid(shared_data, name, msl_m, sep_m):
    first = next(f for f in _capture(shared_data, name) if f.has_position and f.alt_m is not None)
    assert first.alt_m == pytest.approx(msl_m + sep_m, abs=1e-9)


def test_a_gga_without_its_geoid_separation_gives_no_altitude(shared_data):
    fixes = [f for f in _capture(shared_data, "telit-he910.log") if f.has_position]  # ...,109.44,M,,M,,
    assert fixes and all(f.alt_m is None for f in fixes)
    assert ellipsoidal_height_m(109.44, None) is None and ellipsoidal_height_m(None, 1.0) is None


def test_the_receiver_model_writes_msl_plus_separation_and_the_parser_gets_the_height_back():
    data = epoch(LOOP_START, 40.4377, -86.9444, 139.01, FixQuality.RTK_FIXED, sigma_m=0.02)
    gga = next(pynmea2.parse(s) for s in data.decode().split("\r\n") if "GGA" in s)
    assert float(gga.altitude) == pytest.approx(139.01 - GEOID_SEPARATION_M)  # above mean sea level
    assert float(gga.geo_sep) == GEOID_SEPARATION_M
    (fix,), _ = parse_bytes(data)
    assert fix.alt_m == pytest.approx(139.01) and fix.sigma_source == SIGMA_RECEIVER


def test_gpsd_alt_hae_or_msl_plus_its_separation_and_nothing_else():
    base = {"class": "TPV", "mode": 3, "status": 3, "lat": 40.4, "lon": -86.9, "time": "2024-06-01T12:00:00.000Z"}
    assert fix_from_tpv({**base, "altHAE": 139.0, "altMSL": 173.0, "geoidSep": -34.0}).alt_m == 139.0
    assert fix_from_tpv({**base, "altMSL": 173.0, "geoidSep": -34.0}).alt_m == pytest.approx(139.0)
    assert fix_from_tpv({**base, "alt": 173.0}).alt_m is None  # MSL with no separation: datum unknown
    assert fix_from_tpv(base).alt_m is None


def test_a_track_origin_is_in_one_datum_from_a_file_and_from_gpsd(cli, tmp_path):
    """The same receiver through an NMEA file and through (the test) gpsd gives the same origin height."""
    data = loop_stream(laps=1.3, radius_m=15.0)
    fixes = parse_bytes(data)[0]
    (tmp_path / "lap.nmea").write_bytes(data)
    r1 = cli("record-waypoints", "--nmea-file", tmp_path / "lap.nmea", "--auto-close", "--min-length", "40",
             "-o", tmp_path / "file.yaml", "--json")
    assert r1.code == ExitStatus.OK, r1.err
    epochs = [tpv(T0 + 0.2 * i, f.lat_deg, f.lon_deg, f.speed_mps, f.course_deg, alt_hae_m=f.alt_m)
              for i, f in enumerate(fixes)]
    r2 = _record_through_gpsd(cli, epochs, tmp_path / "gpsd.yaml")
    o1, o2 = load_track(tmp_path / "file.yaml").origin, load_track(tmp_path / "gpsd.yaml").origin
    assert o1 is not None and o2 is not None
    assert o1.alt_m == pytest.approx(o2.alt_m, abs=1e-3) == pytest.approx(180.0, abs=1e-3)  # loop_stream's height
    assert r1.json()["origin"]["alt"] == pytest.approx(r2.json()["origin"]["alt"], abs=1e-3)


# --- item 6: no made-up zero ----------------------------------------------------------------------
def _loop_fixes():
    return parse_bytes(loop_stream(laps=1.3, radius_m=15.0))[0]


def test_the_origin_takes_the_first_fix_that_has_an_altitude():
    import dataclasses

    fixes = _loop_fixes()
    no_alt = [dataclasses.replace(f, alt_m=None) for f in fixes[:5]]
    rec = Recorder(RecorderSettings(min_length_m=40.0, auto_close=True))
    for f in no_alt + fixes[5:]:
        rec.offer(f)
    assert rec.origin is not None and rec.origin.alt_m == pytest.approx(fixes[5].alt_m)
    assert (rec.origin.lat_deg, rec.origin.lon_deg) == (fixes[0].lat_deg, fixes[0].lon_deg)  # the first fix's place
    # the altitude moves only z: a point is where it is whatever the origin's height
    a = geodetic_to_local(fixes[9].lat_deg, fixes[9].lon_deg, fixes[9].alt_m, rec.origin)
    b = geodetic_to_local(fixes[9].lat_deg, fixes[9].lon_deg, fixes[9].alt_m, Origin(fixes[0].lat_deg,
                                                                                      fixes[0].lon_deg, 0.0))
    assert float(a[0]) == pytest.approx(float(b[0]), abs=1e-6) and float(a[1]) == pytest.approx(float(b[1]), abs=1e-6)


def _record_through_gpsd(cli, epochs, out):
    """``record-waypoints --gpsd`` of ``epochs`` served by the test gpsd to ``out``: the result (exit 0 checked)."""
    srv = GpsdServer([epochs], period_s=0.001)
    try:
        r = cli("record-waypoints", "--gpsd", srv.address, "--auto-close", "--min-length", "40", "-o", out,
                "--json", "--max-duration", "30")
    finally:
        srv.close()
    assert r.code == ExitStatus.OK, r.err
    return r


def test_a_recording_without_any_altitude_writes_an_origin_without_alt(cli, tmp_path):
    """gpsd's first report (mode 2) has no altitude; a stream that never has one leaves ``alt`` out."""
    fixes = _loop_fixes()
    epochs = [tpv(T0 + 0.2 * i, f.lat_deg, f.lon_deg, f.speed_mps, f.course_deg, mode=2, alt_hae_m=None)
              for i, f in enumerate(fixes)]
    out = tmp_path / "t.yaml"
    r = _record_through_gpsd(cli, epochs, out)
    text = out.read_text()
    origin_line = next(ln for ln in text.splitlines() if ln.startswith("origin:"))
    assert "alt" not in origin_line and r.json()["origin"]["alt"] is None
    t = load_track(out)
    assert t.origin is not None and t.origin.alt_m is None
    show = cli("track", "show", out)
    assert show.code == ExitStatus.OK and "altitude unknown" in show.err  # the table goes to stderr


def test_gpsd_2d_first_then_3d_gives_the_3d_altitude(cli, tmp_path):
    fixes = _loop_fixes()
    epochs = [tpv(T0 + 0.2 * i, f.lat_deg, f.lon_deg, f.speed_mps, f.course_deg,
                  mode=2 if i < 4 else 3, alt_hae_m=None if i < 4 else 139.01)
              for i, f in enumerate(fixes)]
    out = tmp_path / "t.yaml"
    r = _record_through_gpsd(cli, epochs, out)
    assert load_track(out).origin.alt_m == pytest.approx(139.01) and r.json()["origin"]["alt"] == 139.01


def test_origins_without_alt_load_and_parse_as_unknown_never_zero(tmp_path):
    assert Origin.from_mapping({"lat": 40.0, "lon": -86.0}).alt_m is None
    assert parse_origin("40.0,-86.0").alt_m is None and parse_origin("40,-86,139.5").alt_m == 139.5
    assert Origin(40.0, -86.0).as_mapping() == {"lat": 40.0, "lon": -86.0, "alt": None}
    assert Origin(40.0, -86.0).with_altitude(139.0).alt_m == 139.0
    assert Origin(40.0, -86.0, 1.0).with_altitude(139.0).alt_m == 1.0  # a known altitude stays


# --- item 7: the receiver's accuracy, an estimate labelled, satellites from SKY ---------------------------
def test_gpsd_gst_of_the_same_epoch_beats_the_hdop_estimate():
    tp = {"class": "TPV", "mode": 3, "status": 3, "lat": 40.4, "lon": -86.9, "altHAE": 139.0,
          "time": "2024-06-01T12:00:07.200Z", "eph": 11.4}
    g = {"class": "GST", "time": "2024-06-01T12:00:07.200Z", "lat": 0.007, "lon": 0.007, "alt": 0.014}
    f = fix_from_tpv(tp, None, g)
    assert f.sigma_m == pytest.approx(0.0099, abs=1e-4) and f.sigma_source == SIGMA_RECEIVER
    assert not f.sigma_is_estimate
    stale = {**g, "time": "2024-06-01T11:59:00.000Z"}  # another epoch's statistics are not this one's
    e = fix_from_tpv(tp, None, stale)
    assert e.sigma_m == 11.4 and e.sigma_source == SIGMA_ESTIMATE and e.sigma_is_estimate
    assert gst_sigma_m({k: v for k, v in g.items() if k != "time"}, f.time_s) is None  # no time: no match
    assert fix_from_tpv({k: v for k, v in tp.items() if k != "eph"}).sigma_source is None


def test_record_waypoints_through_gpsd_takes_sigma_from_gst_and_satellites_from_sky(cli, tmp_path):
    fixes = _loop_fixes()
    epochs = [sky(used=14) + gst(T0 + 0.2 * i, 0.007, 0.007)
              + tpv(T0 + 0.2 * i, f.lat_deg, f.lon_deg, f.speed_mps, f.course_deg, eph=11.4)
              for i, f in enumerate(fixes)]
    _record_through_gpsd(cli, epochs, tmp_path / "t.yaml")
    rows = list(csv.DictReader(io.StringIO((tmp_path / "t.fixes.csv").read_text())))
    assert rows and all(row["sigma_source"] == "receiver" for row in rows)
    assert all(float(row["sigma_m"]) == pytest.approx(0.0099, abs=1e-4) for row in rows)
    assert all(row["sats"] == "14" for row in rows)


def test_the_live_status_labels_an_estimate_and_shows_satellites():
    import json

    from av4ev_cli.cli.record_cmd import status_fields

    tp = tpv(T0, 40.4377, -86.9444, eph=11.4)
    est = fix_from_tpv(json.loads(tp), json.loads(sky(used=9)))
    own = fix_from_tpv(json.loads(tp), json.loads(sky(used=9)), json.loads(gst(T0, 0.007, 0.007)))
    for fix, want in ((est, "σ 11.400 m (estimate)"), (own, "σ 0.010 m")):
        rec = Recorder(RecorderSettings(min_fix="gps"))
        rec.offer(fix)
        fields = dict(status_fields(rec))
        assert fields["accuracy"] == want and fields["satellites"] == "9"


def test_the_fixes_csv_and_journal_keep_where_sigma_came_from(tmp_path):
    from av4ev_cli.gnss.recorder import fix_from_record, fix_to_record

    f = fix_from_tpv({"class": "TPV", "mode": 3, "status": 3, "lat": 40.4, "lon": -86.9, "altHAE": 139.0,
                      "time": "2024-06-01T12:00:00.000Z", "eph": 2.0})
    assert f.sigma_source == SIGMA_ESTIMATE
    assert fix_from_record(fix_to_record(f)).sigma_source == SIGMA_ESTIMATE
    header, row = fixes_csv_text([f]).splitlines()
    assert header.endswith(",sigma_source") and row.endswith(",estimate")


def test_the_receiver_model_writes_the_satellites_gpsd_needs_for_sky():
    lines = sky_sentences(18, 0.6)
    gsa = [pynmea2.parse(s, check=True) for s in lines if "GSA" in s]
    gsv = [pynmea2.parse(s, check=True) for s in lines if "GSV" in s]
    used = [p for g in gsa for p in g.data[2:14] if p]
    assert len(used) == 18 and len(set(used)) == 18
    assert sum(int(g.num_sv_in_view) for g in gsv if g.msg_num == "1") == 18
    assert all(float(g.hdop) == 0.6 for g in gsa)
    data = epoch(LOOP_START, 40.4377, -86.9444, 139.0, FixQuality.RTK_FIXED, sats=18, with_sky=True)
    (fix,), stats = parse_bytes(data)
    assert fix.sats == 18 and stats.other == len(lines)  # GSA/GSV are others to the parser


def test_a_bag_covariance_of_type_approximated_is_an_estimate():
    from av4ev_cli.gnss.sources.bag import NAVSATFIX, fix_from_message

    msg = {"latitude": 40.4, "longitude": -86.9, "altitude": 139.0, "status": {"status": 2},
           "position_covariance": [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 4e-4], "position_covariance_type": 1}
    assert fix_from_message(NAVSATFIX, msg, 0).sigma_source == SIGMA_ESTIMATE
    assert fix_from_message(NAVSATFIX, {**msg, "position_covariance_type": 2}, 0).sigma_source == SIGMA_RECEIVER
    assert fix_from_message(NAVSATFIX, {**msg, "position_covariance_type": 0}, 0).sigma_source is None


def test_gpsd_first_sky_of_a_session_with_usat_0_gives_unknown_satellites():
    import json

    from av4ev_cli.gnss.sources.gpsd import GpsdCounts, _Reports

    reports = _Reports(GpsdCounts())
    first_sky = line({"class": "SKY", "nSat": 8, "uSat": 0})  # gpsd's first SKY: GSV before any GSA
    one = tpv(T0, 40.4377, -86.9444)
    got = [it for ln in (first_sky, one) for it in reports.items(ln.strip())]
    assert len(got) == 1 and got[0].sats is None
    assert fix_from_tpv(json.loads(one), json.loads(sky(used=12))).sats == 12
