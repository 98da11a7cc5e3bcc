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
    assert summary is not None and summary.statistics is not None and summary.statistics.message_count == 51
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


def _odd_values() -> dict:
    import numpy as np

    return {"nan": math.nan, "inf": -math.inf, "f32": np.float32(1.5), "f64": np.float64(math.nan),
            "i64": np.int64(3), "flag": True, "none": None, "text": "x",
            "nested": {"list": [math.inf, 1.0, (2, math.nan)], 7: np.float32(math.inf)}}


SCRUBBED = {"nan": None, "inf": None, "f32": 1.5, "f64": None, "i64": 3, "flag": True, "none": None, "text": "x",
            "nested": {"list": [None, 1.0, [2, None]], "7": None}}


def test_both_loggers_scrub_values_with_one_function(tmp_path):
    """NaN and inf become null, numpy scalars plain numbers, in the JSON logger and in the drive's log."""
    import numpy as np

    from av4ev_cli.log import run_log
    from av4ev_cli.log.mcap_log import finite_json

    assert finite_json(_odd_values()) == SCRUBBED
    assert type(finite_json({"i": np.int64(3)})["i"]) is int and type(finite_json(np.float32(2.0))) is float
    assert run_log.finite_json is finite_json  # one copy
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    with McapLog(a) as m:
        m.write("/drive/command", _odd_values(), log_time_ns=1)
    rl = run_log.RunLog(b, {"k": "v"}, t0_ns=0)
    try:
        rl.record("/drive/command", 1.0, _odd_values())
    finally:
        rl.close()
    assert [x.payload for x in read_mcap(a)] == [SCRUBBED]
    assert [x.payload for x in read_mcap(b, topics=("/drive/command",))] == [{"t_s": 1.0, **SCRUBBED}]


def test_the_json_output_and_the_logs_share_the_scrubber():
    import json as _json
    from pathlib import Path as _Path

    import numpy as np

    from av4ev_cli.cli import env as cli_env
    from av4ev_cli.jsonsafe import finite_json
    from av4ev_cli.log import run_log

    assert cli_env.finite_json is finite_json and run_log.finite_json is finite_json
    got = finite_json({"ok": np.bool_(True), "path": _Path("/runs/a.mcap"), "x": (np.float32(2.5), float("inf"))})
    assert _json.dumps(got) == '{"ok": true, "path": "/runs/a.mcap", "x": [2.5, null]}'
    assert finite_json({"a": np.array([1.0, np.nan]), "s": {3, 1}}) == {"a": [1.0, None], "s": [1, 3]}
