"""The GNSS link: NMEA fixes and the dual-antenna heading from the emulated receiver's pty, a receiver
unplugged and plugged back (a pty behind a symlink), gpsd's TPV and ATT, the corrections it feeds, and the
iterator it hands record-waypoints."""

from __future__ import annotations

import datetime as dt
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import kart_config

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gnss"))
from _gpsd_server import GpsdServer, att, tpv  # noqa: E402
from _pty_receiver import FakeReceiver, wait_for  # noqa: E402

from av4ev_cli.errors import InputError  # noqa: E402
from av4ev_cli.gnss import nmea_write  # noqa: E402
from av4ev_cli.gnss.fix import Fix, FixQuality  # noqa: E402
from av4ev_cli.gnss.heading import GPSD_ATT, Heading  # noqa: E402
from av4ev_cli.gnss.sources import SourceEvent  # noqa: E402
from av4ev_cli.links.gnss_link import GnssLink  # noqa: E402

LAT, LON = 40.4377, -86.9444


class Corrections:
    """What the link asks of gnss.corrections.Corrections: every fix, and each serial port as it opens."""

    def __init__(self) -> None:
        self.fixes: list[Fix] = []
        self.ports: list[object] = []

    def on_fix(self, fix: Fix) -> None:
        self.fixes.append(fix)

    def attach_receiver_port(self, port: object) -> object:
        self.ports.append(port)
        return port


def epochs(n: int, t0: dt.datetime) -> bytes:
    return b"".join(nmea_write.epoch(t0 + dt.timedelta(seconds=0.1 * i), LAT, LON, 180.0, FixQuality.RTK_FIXED)
                    for i in range(n))


def test_fixes_and_dual_antenna_headings_from_the_emulated_receiver(kart):
    emu = kart(**kart_config(pose=True, slcan_pty=False, mcs_pty=False, seed=2))
    corr = Corrections()
    link = GnssLink(emu.gnss_port, corrections=corr)
    got: list[tuple[float, float, object]] = []  # (stamp, when the listener heard it, item)
    link.add_listener(lambda t, item: got.append((t, time.monotonic(), item)))
    link.discard_input()
    with link:
        time.sleep(1.2)
    fixes = [(t, heard, f) for t, heard, f in got if isinstance(f, Fix)]
    heads = [h for _, _, h in got if isinstance(h, Heading)]
    assert len(fixes) >= 8 and len(heads) >= 8  # 10 Hz, each epoch with its HDT
    assert {h.kind for h in heads} == {"HDT"}
    assert all(t <= heard for t, heard, _ in fixes)  # stamped with the epoch's last byte, before it was handed on
    assert all(f.quality == FixQuality.RTK_FIXED and f.lat_deg is not None for _, _, f in fixes)
    st = link.stats()
    assert st.wire == "gnss" and st.counts["fixes"] == len(fixes) and st.counts["headings"] == len(heads)
    assert st.frames == len(fixes) + len(heads) and st.last_error is None and st.reconnects == 0
    assert len(corr.fixes) == len(fixes) and len(corr.ports) == 1 and hasattr(corr.ports[0], "write")
    assert link.label == f"serial {emu.gnss_port} @ 115200 baud"


def test_a_receiver_unplugged_is_the_last_error_and_plugged_back_a_reconnect(tmp_path):
    rcv = FakeReceiver(tmp_path / "ttyGNSS")
    corr = Corrections()
    link = GnssLink(str(rcv.link), corrections=corr)
    items: list[object] = []
    link.add_listener(lambda t, item: items.append(item))
    try:
        with link:
            rcv.write(epochs(3, dt.datetime(2024, 6, 1, 12, tzinfo=dt.UTC)))
            wait_for(lambda: link.stats().counts.get("fixes", 0) == 3, 5.0)
            rcv.unplug()
            wait_for(lambda: link.stats().last_error is not None, 5.0)
            assert "lost" in link.stats().last_error and "reconnecting" in link.stats().last_error
            rcv.replug()
            wait_for(lambda: link.stats().reconnects == 1, 5.0)
            rcv.write(epochs(2, dt.datetime(2024, 6, 1, 12, 1, tzinfo=dt.UTC)))
            wait_for(lambda: link.stats().counts.get("fixes", 0) == 5, 5.0)
    finally:
        rcv.close()
    kinds = [i.kind for i in items if isinstance(i, SourceEvent)]
    assert kinds == ["disconnected", "reconnected"]  # the events reach the listeners too
    assert len(corr.ports) == 2  # the corrections follow the port that opened again


def test_gpsd_fixes_and_att_headings():
    t0 = time.time()
    srv = GpsdServer([[tpv(t0 + 0.1 * i, LAT, LON) + att(t0 + 0.1 * i, 45.0 + i) for i in range(10)]],
                     period_s=0.02, hold_s=2.0)
    link = GnssLink(gpsd=srv.address)
    got: list[object] = []
    link.add_listener(lambda t, item: got.append(item))
    try:
        with link:
            wait_for(lambda: sum(isinstance(i, Heading) for i in got) == 10, 5.0)
    finally:
        srv.close()
    heads = [i for i in got if isinstance(i, Heading)]
    assert [h.heading_deg for h in heads] == [45.0 + i for i in range(10)] and {h.kind for h in heads} == {GPSD_ATT}
    assert sum(isinstance(i, Fix) for i in got) == 10
    assert link.label == f"gpsd {srv.address}" and link.source.counts.att_headings == 10


def test_the_items_a_source_would_give_with_ticks_while_fixes_flow(tmp_path):
    rcv = FakeReceiver(tmp_path / "ttyGNSS")
    link = GnssLink(str(rcv.link), read_timeout_s=0.1)
    src = link.as_source(tick_s=0.1)
    feeding = threading.Thread(target=lambda: [rcv.write(epochs(1, dt.datetime(2024, 6, 1, 12, 0, i, tzinfo=dt.UTC)))
                                               or time.sleep(0.05) for i in range(30)], daemon=True)
    got: list[tuple[float, object]] = []
    try:
        for item in src:
            if not got:
                feeding.start()
            got.append((time.monotonic(), item))
            if sum(isinstance(i, Fix) for _, i in got) >= 20:
                break
    finally:
        src.close()
        feeding.join(3)
        rcv.close()
    assert not link.running and link.stats().frames >= 20  # closing the source closed the link
    ticks = [t for t, i in got if i is None]
    assert len(ticks) >= 8  # 20 fixes at 20 Hz take a second: a tick at least every 0.1 s meanwhile
    assert max(b - a for a, b in zip(ticks, ticks[1:], strict=False)) < 0.25
    assert src.parser is link.source.parser and src.parser.stats.as_dict()["sentences"] > 0


def test_a_source_never_read_still_closes_its_port(tmp_path):
    rcv = FakeReceiver(tmp_path / "ttyGNSS")
    try:
        src = GnssLink(str(rcv.link)).as_source()
        src.close()
        import os

        from _pty_receiver import fds_on

        assert fds_on(os.ttyname(rcv.slave)) == 1  # only the test's own end is open
    finally:
        rcv.close()


def test_opening_errors_name_the_source_parameter(tmp_path):
    with pytest.raises(InputError) as e:
        GnssLink()
    assert e.value.where == "gnss_port"
    with pytest.raises(InputError) as e:
        GnssLink(str(tmp_path / "nope"))
    assert e.value.where == "port" and "cannot open the serial port" in str(e.value)
    with pytest.raises(InputError) as e:
        GnssLink(gpsd="127.0.0.1:1")
    assert e.value.where == "server"
