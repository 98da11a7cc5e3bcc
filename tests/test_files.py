"""The file layer (av4ev_cli/files.py): input reading, output checks, atomic writes, modes."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from av4ev_cli import files
from av4ev_cli.errors import ExitStatus, InputError


# --- inputs -------------------------------------------------------------------
def test_read_input_text_ok_and_bom(tmp_path):
    p = tmp_path / "a.csv"
    p.write_bytes(b"\xef\xbb\xbf1,2\n")
    assert files.read_input_text(p, "a CSV file") == "1,2\n"
    assert files.read_input_bytes(p) == b"\xef\xbb\xbf1,2\n"


@pytest.mark.parametrize("content, needle", [
    (b"a\x00b", "binary data (NUL byte), expected a CSV file"),
    (b"\xff\xfe\xfa", "not UTF-8 text (byte 0), expected a CSV file"),
])
def test_read_input_text_refuses_binary(tmp_path, content, needle):
    p = tmp_path / "a.csv"
    p.write_bytes(content)
    with pytest.raises(InputError) as ei:
        files.read_input_text(p, "a CSV file")
    assert str(ei.value) == f"{p}: {needle}"


def test_read_input_missing_folder_and_large(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        files.read_input_bytes(tmp_path / "nope")
    with pytest.raises(InputError, match="is a folder, expected an NMEA log"):
        files.read_input_bytes(tmp_path, "an NMEA log")
    big = tmp_path / "big"
    big.write_bytes(b"x" * 101)
    with pytest.raises(InputError, match="larger than the 100 bytes allowed"):
        files.read_input_bytes(big, "a file", max_bytes=100)
    assert files.read_input_bytes(big, max_bytes=101) == b"x" * 101


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc")
def test_read_input_caps_files_of_unknown_size():
    # /proc/self/maps is a regular file that reports size 0: the cap still holds
    with pytest.raises(InputError, match="larger than the 100 bytes"):
        files.read_input_bytes("/proc/self/maps", max_bytes=100)
    # /dev/zero never ends: a device is refused before it is read (issue 22, item 17)
    with pytest.raises(InputError, match="is a device"):
        files.read_input_bytes("/dev/zero", max_bytes=1000)


@pytest.mark.skipif(not Path("/proc/self/mem").exists(), reason="needs /proc")
def test_read_input_io_error_is_one_line():
    with pytest.raises(InputError) as ei:
        files.read_input_bytes("/proc/self/mem")
    assert str(ei.value).startswith("/proc/self/mem: cannot read file: ")
    assert "\n" not in str(ei.value)


# --- outputs ------------------------------------------------------------------
def _mode(p: Path) -> int:
    return p.stat().st_mode & 0o777


@pytest.mark.parametrize("umask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_file_gets_the_umask_mode(tmp_path, umask, expected):
    old = os.umask(umask)
    try:
        files.atomic_write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert _mode(tmp_path / "a.txt") == expected


def test_replaced_file_keeps_its_mode(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("old")
    os.chmod(p, 0o640)
    files.atomic_write_text(p, "new")
    assert p.read_text() == "new" and _mode(p) == 0o640


def test_symlink_is_written_through(tmp_path):
    target = tmp_path / "t.txt"
    target.write_text("old")
    os.chmod(target, 0o600)
    link = tmp_path / "l.txt"
    link.symlink_to(target)
    files.atomic_write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new" and _mode(target) == 0o600


def _enospc(*a, **k):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_write_failure_keeps_the_old_file_and_no_temp(tmp_path, monkeypatch):
    p = tmp_path / "a.txt"
    p.write_text("old")
    monkeypatch.setattr(files.os, "fsync", _enospc)
    with pytest.raises(files.WriteFailed) as ei:
        files.atomic_write_text(p, "new")
    assert ei.value.exit_code == ExitStatus.FAILED and ei.value.errno == errno.ENOSPC
    assert "No space left on device" in str(ei.value) and "left as it was" in str(ei.value)
    assert p.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.txt"]


def test_write_together_is_all_or_nothing(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("A0")
    b.write_text("B0")
    real = os.fsync
    n = []

    def second_fails(fd):
        n.append(fd)
        if len(n) == 2:
            _enospc()
        return real(fd)

    monkeypatch.setattr(files.os, "fsync", second_fails)
    with pytest.raises(files.WriteFailed):
        files.write_together([(a, b"A1"), (b, b"B1")])
    assert (a.read_text(), b.read_text()) == ("A0", "B0")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a", "b"]
    monkeypatch.setattr(files.os, "fsync", real)
    files.write_together([(a, b"A1"), (b, lambda fh: fh.write(b"B1"))])
    assert (a.read_text(), b.read_text()) == ("A1", "B1")


def test_write_failure_in_the_write_itself(tmp_path):
    """A real short write: a file bigger than a 64 KB tmpfs (skipped where mount is not allowed)."""
    import subprocess

    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        p = mnt / "a.bin"
        p.write_bytes(b"old")
        with pytest.raises(files.WriteFailed, match="No space left on device"):
            files.atomic_write_bytes(p, b"x" * 200_000)
        assert p.read_bytes() == b"old" and [x.name for x in mnt.iterdir()] == ["a.bin"]
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def test_check_output_refusals(tmp_path):
    inp = tmp_path / "in.csv"
    inp.write_text("1")
    (tmp_path / "link").symlink_to(inp)
    for path, needle in [
        (inp, "same file as the input"),
        (tmp_path / "link", "same file as the input"),
        (tmp_path, "is a folder"),
        (Path("/dev/full"), "not a regular file"),
        (tmp_path / "no" / "x", "does not exist"),
        (Path("/proc/x.yaml"), "cannot write in folder"),
    ]:
        with pytest.raises(InputError, match=needle):
            files.check_output(path, inputs=[inp], force=True)
    existing = tmp_path / "out"
    existing.write_text("x")
    with pytest.raises(files.OutputExists):
        files.check_output(existing)
    assert files.check_output(existing, force=True) == existing
    assert files.check_output(existing, update=True) == existing
    with pytest.raises(InputError, match="expected an existing file to update"):
        files.check_output(tmp_path / "new", update=True)
    made = files.check_output(tmp_path / "tracks" / "x.yaml", make_folder=True)
    assert made.parent.is_dir()
    with pytest.raises(InputError, match="does not exist"):
        files.check_output(tmp_path / "a" / "b" / "x.yaml", make_folder=True)  # one level only
    assert sorted(x.name for x in tmp_path.iterdir()) == ["in.csv", "link", "out", "tracks"]
