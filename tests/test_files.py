"""The file layer (av4ev_cli/files.py): input reading, output checks, atomic writes, modes."""

from __future__ import annotations

from pathlib import Path

import pytest

from av4ev_cli import files
from av4ev_cli.errors import InputError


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


def test_read_input_caps_files_of_unknown_size():
    # /dev/zero reports size 0 and never ends: the cap still holds
    with pytest.raises(InputError, match="larger than the 1000 bytes"):
        files.read_input_bytes("/dev/zero", max_bytes=1000)


@pytest.mark.skipif(not Path("/proc/self/mem").exists(), reason="needs /proc")
def test_read_input_io_error_is_one_line():
    with pytest.raises(InputError) as ei:
        files.read_input_bytes("/proc/self/mem")
    assert str(ei.value).startswith("/proc/self/mem: cannot read file: ")
    assert "\n" not in str(ei.value)
