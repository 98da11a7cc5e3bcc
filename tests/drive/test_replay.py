"""``--backend replay`` reads its log through the one MCAP reader (:mod:`av4ev_cli.log.mcap_read`), on
real ``av4ev drive --log-raw`` logs: whole, cut short at several byte offsets and by a real ``kill -9``
(replayed up to the cut, with one warning line), and files that are no such log (one line, exit 2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, run_cli

from av4ev_cli.drive.replay import RawLog, load_raw_log, read_raw_log
from av4ev_cli.drive.samples import CameraFrame, GnssFix, ImuSample, McsFeedback
from av4ev_cli.errors import ExitStatus, InputError

RAW_TOPICS = ("/raw/imu", "/raw/gnss", "/mcs/feedback", "/camera/image/raw")


@pytest.fixture(scope="module")
def raw_logs(tmp_path_factory) -> dict[str, Path]:
    """A 20 s pursuit run and a 2 s reactive run (every camera frame, uncompressed), logged raw."""
    d = tmp_path_factory.mktemp("raw")
    out = {}
    for mode, secs in (("pursuit", "20"), ("reactive", "2")):
        p = d / f"{mode}.mcap"
        r = run_cli(["drive", "--mode", mode, "--duration", secs, "--log-raw", "--log", p, "--seed", "5", "--json"],
                    cwd=d)
        assert r.code == ExitStatus.OK, r.err
        out[mode] = p
    return out


def _key(t: float, s) -> tuple:
    """A sample as a hashable value (an image by its bytes)."""
    if isinstance(s, CameraFrame):
        return t, "frame", s.t_s, s.image.shape, s.image.tobytes()
    return (t, type(s).__name__, *(("nan" if isinstance(v, float) and v != v else v) for v in vars(s).values()))


def _in_complete_chunks(path: Path, offset: int) -> int:
    """Raw-input messages in the chunks that end at or before ``offset`` (from the whole file's index)."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import breakup_chunk, make_reader
    from mcap.records import Chunk, Message

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        ids = {c.id for c in summary.channels.values() if c.topic in RAW_TOPICS}
        n = 0
        for ci in summary.chunk_indexes:
            if ci.chunk_start_offset + ci.chunk_length > offset:
                continue
            f.seek(ci.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(f))
            n += sum(isinstance(r, Message) and r.channel_id in ids for r in breakup_chunk(chunk))
    return n


def _data_offset(path: Path, frac: float) -> int:
    """The byte ``frac`` of the way through the log's chunks (not the file: its summary and attachments vary with
    how many chunks the wall clock's flushes made, which a loaded machine changes)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 4
    first = min(ci.chunk_start_offset for ci in summary.chunk_indexes)
    last = max(ci.chunk_start_offset + ci.chunk_length for ci in summary.chunk_indexes)
    return int(first + frac * (last - first))


def _commands(path: Path) -> list[dict]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/drive/command"])]


@pytest.mark.parametrize("mode", ["pursuit", "reactive"])
def test_a_whole_log_is_read_whole(raw_logs, mode):
    raw = load_raw_log(raw_logs[mode])
    assert raw.cut is None and raw.warning is None
    kinds = {type(s) for _, s in raw.samples}
    assert kinds == ({CameraFrame, GnssFix, ImuSample, McsFeedback} if mode == "reactive"
                     else {GnssFix, ImuSample, McsFeedback})
    ts = [t for t, _ in raw.samples]
    assert ts == sorted(ts) and ts[-1] > (19.5 if mode == "pursuit" else 1.5)
    assert raw.meta["mode"] == mode and "t0_ns" in raw.meta
    assert _in_complete_chunks(raw_logs[mode], raw_logs[mode].stat().st_size) == len(raw.samples)
    samples, meta = read_raw_log(raw_logs[mode])  # the older entry point
    assert meta == raw.meta and [_key(*x) for x in samples] == [_key(*x) for x in raw.samples]


@pytest.mark.parametrize("mode", ["pursuit", "reactive"])
@pytest.mark.parametrize("frac", [0.45, 0.6, 0.8, 0.95])
def test_a_log_cut_short_is_read_up_to_the_cut(raw_logs, tmp_path, mode, frac):
    """The bytes of a log up to an offset, as a power loss leaves it: no summary, the last chunk torn."""
    src = raw_logs[mode]
    full = load_raw_log(src)
    data = src.read_bytes()
    offset = _data_offset(src, frac)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:offset])
    expected = _in_complete_chunks(src, offset)
    assert 0 < expected < len(full.samples)
    got = load_raw_log(cut)
    assert isinstance(got, RawLog) and got.cut is not None
    assert len(got.samples) == expected  # every complete chunk, nothing of the torn one
    whole = {_key(*x) for x in full.samples}
    assert all(_key(*x) in whole for x in got.samples)
    w = got.warning
    assert w is not None and "\n" not in w and str(cut) in w and "cut short" in w and "Error" not in w


@pytest.mark.parametrize("keep", [-1, -60, -400])
def test_a_log_missing_only_its_summary_is_read_whole(raw_logs, tmp_path, keep):
    src = raw_logs["pursuit"]
    full = load_raw_log(src)
    cut = tmp_path / "tail.mcap"
    cut.write_bytes(src.read_bytes()[:keep])
    got = load_raw_log(cut)
    assert got.cut is not None and got.warning is not None
    assert [_key(*x) for x in got.samples] == [_key(*x) for x in full.samples]


def test_a_cut_log_replays_to_the_cut_with_the_same_commands(raw_logs, tmp_path, cli):
    src = raw_logs["pursuit"]
    data = src.read_bytes()
    cut, again = tmp_path / "cut.mcap", tmp_path / "again.mcap"
    cut.write_bytes(data[: _data_offset(src, 0.7)])
    got, full = load_raw_log(cut), load_raw_log(src)
    kept = {_key(*x) for x in got.samples}
    first_lost = min(t for t, s in full.samples if _key(t, s) not in kept)
    r = cli("drive", "--mode", "pursuit", "--backend", "replay", "--input", cut, "--log", again, "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["backend"] == "replay" and s["ended"] == "end-of-log"
    assert [ln for ln in r.err.splitlines() if "cut short" in ln] == [f"warning: {got.warning}"]  # said once
    assert s["sim_time_s"] == pytest.approx(got.samples[-1][0], abs=0.021)
    a = [c for c in _commands(src) if c["t_s"] < first_lost]
    b = [c for c in _commands(again) if c["t_s"] < first_lost]
    assert len(a) > 100 and a == b  # up to the cut, the same inputs gave the same commands


def test_a_killed_run_replays_to_where_it_was_killed(tmp_path, cli):
    """``kill -9`` of a real ``av4ev drive --log-raw --realtime``: its log replays up to the last chunk."""
    log = tmp_path / "killed.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    p = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "drive", "--mode", "pursuit", "--realtime",
                          "--duration", "30", "--log-raw", "--log", str(log), "--json"], env=env, cwd=tmp_path,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 150_000):
            time.sleep(0.05)  # the attachments are written first (~110 kB)
        time.sleep(3.0)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    got = load_raw_log(log)
    assert got.cut is not None and got.warning is not None and "cut short" in got.warning
    assert got.samples[-1][0] >= 1.0  # of about 3 s driven, at most about a second is lost
    r = cli("drive", "--mode", "pursuit", "--backend", "replay", "--input", log, "--log", tmp_path / "again.mcap",
            "--json")
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["ended"] == "end-of-log"


def _not_a_raw_log(tmp_path: Path, what: str, raw: Path) -> Path:
    p = tmp_path / f"{what}.mcap"
    rng = np.random.default_rng(3)
    if what == "empty":
        p.write_bytes(b"")
    elif what == "text":
        p.write_text("time,x,y\n0,1,2\n")
    elif what == "garbage":
        p.write_bytes(rng.integers(0, 256, 20_000, dtype=np.uint8).tobytes())
    elif what == "magic-then-garbage":
        p.write_bytes(b"\x89MCAP0\r\n" + rng.integers(0, 256, 20_000, dtype=np.uint8).tobytes())
    elif what == "magic-then-zeros":
        p.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 50)
    elif what.startswith("first-"):
        p.write_bytes(raw.read_bytes()[: int(what.split("-")[1])])
    elif what == "json-log":
        from av4ev_cli.log.mcap_log import McapLog

        with McapLog(p) as m:
            m.write("/gnss/fix", {"lat": 1.0})
    elif what == "folder":
        p.mkdir()
    return p


@pytest.mark.parametrize("what, says", [
    ("empty", "not an MCAP file"), ("text", "not an MCAP file"), ("garbage", "not an MCAP file"),
    ("magic-then-garbage", "not a readable MCAP log"), ("magic-then-zeros", "av4ev"),
    ("first-5", "not a readable MCAP log"), ("first-8", "not a readable MCAP log"),
    ("first-300", "not a readable MCAP log"), ("first-3000", "cut short before its first raw input"),
    ("json-log", "no av4ev metadata"), ("folder", "no metadata.yaml"), ("missing", "file not found"),  # a folder: rosbag2
])
def test_what_is_no_raw_log_is_one_line_and_exit_2(raw_logs, tmp_path, cli, what, says):
    p = _not_a_raw_log(tmp_path, what, raw_logs["pursuit"])
    with pytest.raises(InputError, match=says):
        load_raw_log(p)
    out = tmp_path / "out.mcap"
    r = cli("drive", "--mode", "pursuit", "--backend", "replay", "--input", p, "--log", out)
    assert r.code == ExitStatus.USAGE and says in r.err and str(p) in r.err
    assert len(r.err.strip().splitlines()) == 1 and "Traceback" not in r.err
    assert not out.exists()  # nothing written


def test_a_drive_log_without_raw_inputs_is_refused(tmp_path, cli):
    plain = tmp_path / "plain.mcap"
    assert cli("drive", "--mode", "pursuit", "--duration", "1", "--log", plain).code == ExitStatus.OK
    with pytest.raises(InputError, match="no raw inputs; record it with av4ev drive --log-raw"):
        load_raw_log(plain)


def test_a_closed_log_with_a_bad_chunk_is_read_up_to_it(raw_logs, tmp_path):
    from mcap.reader import make_reader

    src = raw_logs["pursuit"]
    with open(src, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 3
    ci = sorted(summary.chunk_indexes, key=lambda c: c.message_start_time)[1]
    data = bytearray(src.read_bytes())
    mid = ci.chunk_start_offset + ci.chunk_length // 2
    data[mid : mid + 64] = bytes(64)  # zeros over the middle of the second chunk's compressed records
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    got, full = load_raw_log(bad), load_raw_log(src)
    assert got.cut is not None and got.damaged_inside
    assert got.warning is not None and "damaged" in got.warning and "\n" not in got.warning
    assert 0 < len(got.samples) < len(full.samples)
    whole = {_key(*x) for x in full.samples}
    assert all(_key(*x) in whole for x in got.samples)
    both = tmp_path / "both.mcap"  # damaged and cut short: the scan checks each chunk's CRC too
    both.write_bytes(bytes(data[: len(data) * 2 // 3]))
    scanned = load_raw_log(both)
    assert not scanned.damaged_inside and scanned.warning is not None and "cut short" in scanned.warning
    assert [_key(*x) for x in scanned.samples] == [_key(*x) for x in got.samples]
