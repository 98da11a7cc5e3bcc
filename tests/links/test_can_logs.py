"""Recorded CAN logs that are not whole: python-can's own writers make them, then they are cut short, emptied,
given a bad line or a frame no bus carries (issue 22, item 15). The replay goes on past what it cannot read,
counts it, says where a log was cut, and refuses what is not a log at all."""

from __future__ import annotations

import math
from pathlib import Path

import can
import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.links.can_bus import open_writer
from av4ev_cli.links.can_logs import READ_SUFFIXES, ReplayStats, read_log
from av4ev_cli.links.dbc import load_dbc

N = 300
TEXT = (".asc", ".log", ".trc", ".csv")


def frames(n: int = N, t0: float = 50.0) -> list[can.Message]:
    return [can.Message(timestamp=t0 + i * 0.01, arbitration_id=0x100 + i % 5, is_extended_id=False,
                        data=bytes([55 + i % 10, 0, 0, 1])) for i in range(n)]


def write(path: Path, msgs: list[can.Message]) -> Path:
    """The log as python-can's writer for its suffix writes it (.mcap: this tool's writer)."""
    w = open_writer(path, load_dbc()) if path.suffix == ".mcap" else can.Logger(str(path))
    for m in msgs:
        w.on_message_received(m)
    w.stop()
    return path


def replay(path: Path) -> tuple[list[can.Message], ReplayStats]:
    st = ReplayStats()
    return list(read_log(path, st)), st


def ids(msgs: list[can.Message]) -> list[tuple[int, bytes]]:
    return [(m.arbitration_id, bytes(m.data)) for m in msgs]


@pytest.mark.parametrize("suffix", READ_SUFFIXES)
def test_a_whole_log_reads_clean(tmp_path, suffix):
    got, st = replay(write(tmp_path / f"run{suffix}", frames()))
    assert ids(got) == ids(frames()) and st.frames == N
    assert (st.stopped, st.skipped, st.warning) == (None, 0, None)
    assert st.read_s == pytest.approx(2.99, abs=0.01)


@pytest.mark.parametrize("suffix", READ_SUFFIXES)
def test_a_log_cut_short_says_how_far_it_was_read(tmp_path, suffix):
    whole = write(tmp_path / f"run{suffix}", frames()).read_bytes()
    cut = tmp_path / f"cut{suffix}"
    cut.write_bytes(whole[: len(whole) * 2 // 3 + 7])  # +7: mid-line, mid-object
    got, st = replay(cut)
    assert 100 < len(got) < N and ids(got) == ids(frames())[: len(got)]  # every frame read is whole and right
    assert st.stopped is not None and st.stopped.startswith("the log is cut short (")
    assert f"replayed its first {len(got)} frames ({st.read_s:.1f} s)" in st.stopped and st.warning == st.stopped
    assert st.skipped == 0  # the cut line is not counted as a bad one


def test_how_each_cut_is_seen(tmp_path):
    seen = {}
    for suffix in READ_SUFFIXES:
        whole = write(tmp_path / f"run{suffix}", frames()).read_bytes()
        (tmp_path / f"cut{suffix}").write_bytes(whole[: len(whole) // 2 + 7])
        seen[suffix] = replay(tmp_path / f"cut{suffix}")[1].stopped
    for suffix in TEXT:
        assert "(its last line has no end)" in seen[suffix]
    assert f"of the {len((tmp_path / 'run.blf').read_bytes())} bytes its header gives" in seen[".blf"]
    assert "(it ends in the middle of a record)" in seen[".mcap"]


def test_an_asc_without_its_end_and_a_blf_never_closed(tmp_path):
    asc = write(tmp_path / "run.asc", frames())
    text = asc.read_text()
    asc.write_text(text[: text.lower().index("end triggerblock")])  # cut at a line's end, before the last line
    got, st = replay(asc)
    assert len(got) == N and st.stopped is not None and "(no End TriggerBlock)" in st.stopped
    blf = tmp_path / "killed.blf"  # a logger killed after its last sync: the header was never finished
    w = open_writer(blf, sync_s=0.0)
    for m in frames():
        w.on_message_received(m)
    w.sync()
    got, st = replay(blf)
    w.abort()
    assert len(got) == N and st.stopped is not None and "its logger never closed it" in st.stopped


@pytest.mark.parametrize("suffix", READ_SUFFIXES)
def test_an_empty_file_is_not_a_log(tmp_path, suffix):
    (tmp_path / f"e{suffix}").write_bytes(b"")
    with pytest.raises(InputError, match=r"is empty \(0 bytes\): not a CAN log"):
        replay(tmp_path / f"e{suffix}")


@pytest.mark.parametrize("suffix", READ_SUFFIXES)
def test_hello_world_is_not_a_log(tmp_path, suffix):
    (tmp_path / f"h{suffix}").write_text("hello world\n")
    with pytest.raises(InputError, match="not a CAN log|not an MCAP file|not a .blf log"):
        replay(tmp_path / f"h{suffix}")


@pytest.mark.parametrize("suffix", READ_SUFFIXES)
def test_a_log_with_no_frames(tmp_path, suffix):
    path = write(tmp_path / f"none{suffix}", [])
    if suffix in (".log", ".trc"):  # python-can writes nothing at all for them: an empty file
        assert path.stat().st_size == 0
        with pytest.raises(InputError, match="is empty"):
            replay(path)
        return
    got, st = replay(path)  # its header is there: a log, with nothing in it
    assert got == [] and st.no_frames and st.warning == "the log holds no frames"


BAD_LINES = {".asc": " 1.505000 1  zz1             Rx   d 4 00 00 00 00\n",
             ".log": "(51.xx) vcan0 10G#zz\n",
             ".trc": "    150      1500.000 DT  1     junk Rx -  4    37 00 00 01\n",
             ".csv": "50.5,0xZZ,0,0,0,4,@@@\n"}


@pytest.mark.parametrize("suffix", TEXT)
def test_one_bad_line_mid_file_is_skipped_and_counted(tmp_path, suffix):
    path = write(tmp_path / f"run{suffix}", frames())
    lines = path.read_text().splitlines(keepends=True)
    at = len(lines) // 2
    path.write_text("".join(lines[:at] + [BAD_LINES[suffix]] + lines[at:]))
    got, st = replay(path)
    assert ids(got) == ids(frames()) and st.stopped is None  # the replay went on past it
    assert st.skipped == 1 and st.first_skipped is not None and st.first_skipped.startswith(f"line {at + 1}: ")
    assert [round(m.timestamp - got[0].timestamp, 3) for m in got[-2:]] == [2.98, 2.99]  # the same time base after


def test_many_bad_lines_and_a_bad_first_line(tmp_path):
    path = write(tmp_path / "run.log", frames())
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("garbage\n" + "".join(line + ("(x) y z\n" if i % 10 == 0 else "") for i, line in enumerate(lines)))
    got, st = replay(path)
    assert ids(got) == ids(frames()) and st.skipped == 1 + N // 10
    assert st.first_skipped == "line 1: not enough values to unpack (expected 3, got 1)"


@pytest.mark.parametrize("suffix", [".log", ".asc", ".trc", ".csv"])
def test_a_33_bit_id_is_skipped_and_said(tmp_path, suffix):
    msgs = frames(20)
    msgs.insert(10, can.Message(timestamp=50.095, arbitration_id=0x123456789, is_extended_id=True, data=b"\x01",
                                check=False))
    got, st = replay(write(tmp_path / f"id{suffix}", msgs))
    assert ids(got) == ids(frames(20)) and st.skipped == 1, st
    assert "123456789" in (st.first_skipped or "") and ("29 bits" in (st.first_skipped or ""))


@pytest.mark.parametrize("bad_t", [1e300, -5.0, math.inf, math.nan])
@pytest.mark.parametrize("suffix", [".log", ".csv"])
def test_timestamps_no_bus_has(tmp_path, suffix, bad_t):
    msgs = frames(20)
    at = 0 if bad_t < 0 else 5  # python-can's candump writer raises a time before the first frame's to it
    msgs[at] = can.Message(timestamp=bad_t, arbitration_id=0x101, is_extended_id=False, data=bytes(4))
    path = write(tmp_path / f"t{suffix}", msgs)
    got, st = replay(path)
    assert len(got) == 19 and st.skipped == 1 and "timestamp" in (st.first_skipped or ""), st
    assert all(0 <= m.timestamp < 1e10 for m in got)
    assert len(list(read_log(path, realtime=True))) == 19  # pacing never waits for the bad one


def test_python_cans_log_lines_are_counted_not_printed(tmp_path, capsys):
    path = write(tmp_path / "run.trc", frames(20))
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:-3] + ["      17         x\n"] + lines[-3:]))  # too few columns: TRCReader logs
    got, st = replay(path)
    assert len(got) == 20 and st.skipped == 1 and "TRCReader: Failed to parse message" in (st.first_skipped or "")
    assert capsys.readouterr().err == ""
