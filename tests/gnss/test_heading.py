"""Dual-antenna heading: HDT (pynmea2) and Septentrio $PSSN,HRP, the yaw convention and the shipped offset."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from av4ev_cli.gnss.heading import HeadingParser, hdt, heading_from_yaw, hrp, yaw_from_heading
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]


def test_yaw_convention():
    assert yaw_from_heading(0.0, 0.0) == pytest.approx(math.pi / 2)  # north is +y
    assert yaw_from_heading(90.0, 0.0) == pytest.approx(0.0)  # east is +x
    assert yaw_from_heading(180.0, -90.0) == pytest.approx(0.0)  # lateral baseline: 90 deg off
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        for off in (-90.0, 90.0, 12.5):
            assert yaw_from_heading(heading_from_yaw(yaw, off), off) == pytest.approx(yaw)


def test_parser_reads_hdt_and_hrp_through_garbage_and_chunks():
    good = f"{hdt(123.4)}\r\n\x00\xff junk $GNHDT,5,T*00\r\n{hrp(271.25)}\r\n$PSSN,HRP,1,2,,,,*00\r\n"
    empty = "PSSN,HRP,000000.00,010624,,,,,,,18,0,,"
    cs = 0
    for ch in empty.encode():
        cs ^= ch
    stream = (good + f"${empty}*{cs:02X}\r\n" + "$GNGGA,1*00\r\n").encode("latin-1")
    p = HeadingParser()
    out = []
    for i in range(0, len(stream), 7):
        out += list(p.feed(stream[i:i + 7]))
    assert [(h.kind, h.heading_deg) for h in out] == [("HDT", pytest.approx(123.4)), ("HRP", pytest.approx(271.25))]
    assert p.bad == 2  # the two bad checksums


def test_shipped_vehicle_has_the_lateral_baseline():
    g = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml").gnss
    assert abs(g.heading_offset_deg) == 90.0
    assert g.antenna_y_m != 0.0 and math.copysign(1, g.antenna_y_m) == -math.copysign(1, g.heading_offset_deg)
