"""The drive's log on disk (issue 22 item 10): an old log is replaced only once the new one is whole, and a full
disk ends the run in one line (exit 1) with the old file byte for byte as it was.

The full disk is simulated where the log's bytes go (``log_file._open_fd``): the file takes ``room`` bytes,
then every write fails with ENOSPC, as a real one does; one test fills a real file size limit
(``RLIMIT_FSIZE``, no root needed) under a real ``av4ev drive``.
"""

from __future__ import annotations

import errno
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO, run_cli

from av4ev_cli.errors import ExitStatus, WorkFailed
from av4ev_cli.log import log_file
from av4ev_cli.log.log_file import LogFile


class FullDisk:
    """A file that takes ``room`` bytes, then fails with ENOSPC (a partial write first, as the kernel does)."""

    def __init__(self, raw, room: int) -> None:
        self.raw, self.room = raw, room

    def write(self, data) -> int:
        if self.room <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        n = self.raw.write(bytes(data[: self.room]))
        self.room -= n
        return n

    def __getattr__(self, name):
        return getattr(self.raw, name)


@pytest.fixture
def disk_room(monkeypatch):
    """``disk_room(n)``: from now on a log file has room for ``n`` bytes."""

    def set_room(room: int) -> None:
        monkeypatch.setattr(log_file, "_open_fd", lambda fd: FullDisk(os.fdopen(fd, "r+b", buffering=0), room))

    return set_room


def _partials(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.partial.mcap"))


def test_the_old_file_stays_until_the_new_log_is_whole(tmp_path):
    old = tmp_path / "keep.mcap"
    old.write_bytes(b"the old log")
    old.chmod(0o640)
    f = LogFile(old)
    assert f.replacing and f.written != old and f.written.parent == tmp_path
    assert f.write(b"new log") == 7 and f.tell() == 7
    assert old.read_bytes() == b"the old log" and f.written.read_bytes() == b"new log"
    f.finish()
    assert old.read_bytes() == b"new log" and old.stat().st_mode & 0o777 == 0o640 and not _partials(tmp_path)


def test_a_new_log_is_written_under_its_own_name(tmp_path):
    f = LogFile(tmp_path / "new.mcap")
    assert not f.replacing and f.written == tmp_path / "new.mcap"
    f.write(b"abc")
    f.finish()
    assert (tmp_path / "new.mcap").read_bytes() == b"abc" and not _partials(tmp_path)


def test_after_a_failed_write_the_position_moves_on_and_the_failure_is_one_line(tmp_path, disk_room):
    disk_room(5)
    old = tmp_path / "keep.mcap"
    old.write_bytes(b"old")
    f = LogFile(old)
    assert f.write(b"0123456789") == 10 and f.error is not None and f.error.errno == errno.ENOSPC
    assert f.seek(0, os.SEEK_END) == 10 and f.seek(2) == 2 and f.write(b"xy") == 2 and f.tell() == 4
    with pytest.raises(WorkFailed) as err:
        f.finish()
    message = str(err.value)
    assert "\n" not in message and "No space left on device" in message and f"the earlier {old} was left" in message
    assert old.read_bytes() == b"old" and f.written.read_bytes() == b"01234" and str(f.written) in message


def _drive(tmp_path: Path, log: Path, *extra: str, duration_s: float = 20):
    return run_cli(["drive", "--mode", "pursuit", "--duration", str(duration_s), "--log", log, *extra],
                   cwd=tmp_path)


def test_a_full_disk_keeps_the_old_log_byte_for_byte(tmp_path, disk_room):
    keep = tmp_path / "keep.mcap"
    assert _drive(tmp_path, keep, duration_s=1).code == ExitStatus.OK
    before = keep.read_bytes()
    disk_room(300_000)  # the attachments (~110 kB) and a few seconds of driving
    r = _drive(tmp_path, keep, "--force", "--json")
    assert r.code == ExitStatus.FAILED and r.out == ""
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0] and "unexpected" not in lines[0], r.err
    assert keep.read_bytes() == before
    [partial] = _partials(tmp_path)
    assert str(partial) in lines[0] and 200_000 < partial.stat().st_size <= 300_000
    i = run_cli(["log", "info", partial, "--json"]).json()  # what was logged up to the full disk, readable
    assert i["recovered"] and not i["complete"] and 0 < i["duration_s"] < 20
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["keep.mcap", partial.name])  # nothing else


def test_a_full_disk_without_an_old_log_leaves_the_log_so_far(tmp_path, disk_room):
    disk_room(300_000)
    new = tmp_path / "new.mcap"
    r = _drive(tmp_path, new)
    assert r.code == ExitStatus.FAILED and len(r.err.strip().splitlines()) == 1, r.err
    assert "it holds the log up to the failure" in r.err
    assert run_cli(["log", "info", new, "--json"]).json()["recovered"] and not _partials(tmp_path)


def test_no_room_even_for_the_attachments_leaves_no_file(tmp_path, disk_room):
    keep = tmp_path / "keep.mcap"
    keep.write_bytes(b"old")
    disk_room(1000)
    r = _drive(tmp_path, keep, "--force")
    assert r.code == ExitStatus.FAILED and "nothing was logged" in r.err and len(r.err.strip().splitlines()) == 1
    assert keep.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["keep.mcap"]


def test_a_real_file_size_limit_under_a_real_drive(tmp_path):
    """The kernel refuses the write (EFBIG past RLIMIT_FSIZE; Python ignores SIGXFSZ): the same one line."""
    keep = tmp_path / "keep.mcap"
    assert _drive(tmp_path, keep, duration_s=1).code == ExitStatus.OK
    before = keep.read_bytes()

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (400_000, 400_000))

    p = subprocess.run([sys.executable, "-m", "av4ev_cli", "drive", "--mode", "pursuit", "--duration", "30",
                        "--log", str(keep), "--force"], cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO)},
                       preexec_fn=limit, capture_output=True, text=True, timeout=300)
    assert p.returncode == ExitStatus.FAILED, p.stderr
    assert p.stderr.strip().splitlines() == [p.stderr.strip()] and "File too large" in p.stderr, p.stderr
    assert keep.read_bytes() == before and len(_partials(tmp_path)) == 1
