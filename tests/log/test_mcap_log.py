"""The MCAP logger: JSON channels, a reader, a torn file after a kill, a file that is not MCAP."""

from __future__ import annotations

import math

import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.log.mcap_log import McapLog, ReadStats, read_mcap


def test_write_and_read_back(tmp_path):
    path = tmp_path / "a.mcap"
    with McapLog(path) as log:
        log.channel("/can/TBWS_Feedback", "av4ev.CanFrame", {"type": "object", "properties": {"id": {"type": "integer"}}})
        for i in range(50):
            log.write("/can/TBWS_Feedback", {"id": 257, "speed": i / 10}, log_time_ns=1_000_000_000 + i)
        log.write("/can/error", {"x": math.nan}, log_time_ns=2_000_000_000)
    msgs = list(read_mcap(path))
    assert len(msgs) == 51
    assert msgs[0].topic == "/can/TBWS_Feedback" and msgs[0].payload == {"id": 257, "speed": 0.0}
    assert msgs[49].log_time_ns == 1_000_000_049
    assert msgs[50].payload == {"x": None}
    assert [m.topic for m in read_mcap(path, prefix="/can/err")] == ["/can/error"]
    # the official reader sees the summary
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count == 51
    assert {c.message_encoding for c in summary.channels.values()} == {"json"}


def test_a_killed_writer_leaves_a_readable_file(tmp_path):
    path = tmp_path / "k.mcap"
    log = McapLog(path, sync_s=0.0)  # every write synced
    for i in range(20):
        log.write("/t", {"i": i}, log_time_ns=i)
    # no close(): what a kill -9 leaves, and a torn last record as well
    data = path.read_bytes()
    (tmp_path / "torn.mcap").write_bytes(data[:-5])
    st = ReadStats()
    got = list(read_mcap(path, stats=st))
    assert [m.payload["i"] for m in got] == list(range(20))
    st2 = ReadStats()
    got2 = list(read_mcap(tmp_path / "torn.mcap", stats=st2))
    assert [m.payload["i"] for m in got2] == list(range(19)) and st2.truncated
    log.close()


def test_not_mcap(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_text("hello")
    with pytest.raises(InputError, match="not an MCAP"):
        list(read_mcap(p))
    with pytest.raises(InputError, match="cannot read"):
        list(read_mcap(tmp_path / "missing.mcap"))
