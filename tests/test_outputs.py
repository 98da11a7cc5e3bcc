"""Issue 8 parts 1-5 through the commands: an output never destroys an input, shipped files are
read-only, overwriting needs --force, modes, bad paths and full disks give one line."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from av4ev_cli import files
from av4ev_cli.errors import ExitStatus
from av4ev_cli.resources import shipped_dir
from av4ev_cli.track import load_track

SHIPPED_GP = shipped_dir("tracks") / "purdue-gp.yaml"


def _square_csv(path: Path, n: int = 40, r: float = 50.0) -> Path:
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rows = "\n".join(f"{r * np.cos(t):.4f},{r * np.sin(t):.4f},3.0,3.0" for t in th)
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + rows + "\n")
    return path


def _one_line(res, code: int) -> str:
    assert res.code == code, (res.code, res.err)
    lines = [ln for ln in res.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in res.err, res.err
    return lines[0]


def _no_temp_files(folder: Path) -> None:
    left = [p.name for p in folder.iterdir() if p.name.startswith(".") and p.name.endswith(".tmp")]
    assert not left, left


@pytest.fixture
def gp(tmp_path) -> Path:
    dst = tmp_path / "gp.yaml"
    shutil.copy(SHIPPED_GP, dst)
    return dst


@pytest.fixture
def no_solve(monkeypatch):
    """Fail the test if the race line is solved: refusals must come before the work."""
    import av4ev_cli.raceline as rl

    def boom(*a, **k):
        raise AssertionError("optimize ran although the output was refused")

    monkeypatch.setattr(rl, "optimize", boom)


# --- 1. an output never destroys an input -----------------------------------------
def test_track_import_output_same_as_input(cli, tmp_path):
    csv = _square_csv(tmp_path / "m.csv")
    before = csv.read_bytes()
    line = _one_line(cli("track", "import", "--tum", csv, "-o", csv, "--force"), 2)
    assert "same file as the input" in line and str(csv) in line
    assert csv.read_bytes() == before


@pytest.mark.parametrize("kind", ["symlink", "hardlink", "dotdot"])
def test_track_import_output_linked_to_input(cli, tmp_path, kind):
    csv = _square_csv(tmp_path / "m.csv")
    before = csv.read_bytes()
    if kind == "symlink":
        out = tmp_path / "link.yaml"
        out.symlink_to(csv)
    elif kind == "hardlink":
        out = tmp_path / "hard.yaml"
        os.link(csv, out)
    else:
        (tmp_path / "sub").mkdir()
        out = tmp_path / "sub" / ".." / "m.csv"
    line = _one_line(cli("track", "import", "--tum", csv, "-o", out, "--force"), 2)
    assert "same file as the input" in line
    assert csv.read_bytes() == before


def test_optimize_output_same_as_track(cli, gp, no_solve):
    before = gp.read_bytes()
    for flag in ("-o", "--plot"):
        target = gp if flag == "-o" else gp.with_suffix(".png")
        if flag == "--plot":
            target.symlink_to(gp)
        line = _one_line(cli("optimize-raceline", gp, flag, target, "--force"), 2)
        assert "same file as the input" in line or "must end in" in line
    assert gp.read_bytes() == before


def test_outputs_of_one_command_must_differ(cli, gp, tmp_path, no_solve):
    out = tmp_path / "x.pdf"
    line = _one_line(cli("optimize-raceline", gp, "-o", out, "--plot", out), 2)
    assert "same file as -o" in line


@pytest.mark.parametrize("args", [
    ["track", "import", "--tum", "IN", "-o", "/dev/full", "--force"],
    ["optimize-raceline", "purdue-gp", "-o", "/dev/full", "--force"],
    ["track", "show", "purdue-gp", "--plot", "FULL.png", "--force"],
    ["track", "import", "--tum", "IN", "-o", "FIFO", "--force"],
])
def test_device_outputs_refused(cli, tmp_path, args, no_solve):
    (tmp_path / "full.png").symlink_to("/dev/full")
    os.mkfifo(tmp_path / "fifo")
    subs = {"IN": str(_square_csv(tmp_path / "m.csv")), "FULL.png": str(tmp_path / "full.png"),
            "FIFO": str(tmp_path / "fifo")}
    line = _one_line(cli(*[subs.get(a, a) for a in args]), 2)
    assert "not a regular file" in line
    assert Path("/dev/full").is_char_device()


# --- 2. shipped files are read-only ------------------------------------------------
def test_write_track_on_shipped_track_writes_a_local_copy(cli, tmp_path):
    before = SHIPPED_GP.read_bytes()
    res = cli("optimize-raceline", "purdue-gp", "--write-track", "--step", "3", "--json")
    assert res.code == ExitStatus.OK, res.err
    copy = tmp_path / "tracks" / "purdue-gp.yaml"
    assert res.json()["track_file"] == str(copy)
    assert f"purdue-gp is a shipped track, which is never written: the race line goes to a copy, {copy}" in res.err
    assert SHIPPED_GP.read_bytes() == before
    assert load_track(copy).raceline is not None
    # the copy differs from the shipped file only in its raceline: block
    assert _outside_raceline(copy.read_text()) == _outside_raceline(before.decode())
    # a second run on the shipped file refuses to replace the copy without --force
    line = _one_line(cli("optimize-raceline", SHIPPED_GP, "--write-track", "--step", "3"), 2)
    assert str(copy) in line and "add --force" in line
    assert cli("optimize-raceline", SHIPPED_GP, "--write-track", "--step", "3", "--force").code == ExitStatus.OK
    assert SHIPPED_GP.read_bytes() == before


def test_write_track_from_the_source_checkout_refuses_to_write_the_shipped_file(cli, no_solve):
    repo = Path(__file__).resolve().parents[1]
    if (repo / "tracks").resolve() != SHIPPED_GP.parent.resolve():
        pytest.skip("installed package: the shipped tracks are not the checkout's")
    before = SHIPPED_GP.read_bytes()
    line = _one_line(cli("optimize-raceline", "purdue-gp", "--write-track", cwd=repo), 2)
    assert "shipped track and is never written" in line and SHIPPED_GP.read_bytes() == before


def test_the_installed_package_is_never_an_output(cli, tmp_path):
    import av4ev_cli

    inside = Path(av4ev_cli.__file__).parent / "_shipped_test_output.yaml"
    line = _one_line(cli("track", "import", "--tum", _square_csv(tmp_path / "m.csv"), "-o", inside, "--force"), 2)
    assert "shipped inside the installed package" in line
    assert not inside.exists()


def _outside_raceline(text: str) -> list[str]:
    """The file's lines with the top-level raceline: block taken out."""
    out, inside = [], False
    for line in text.splitlines(keepends=True):
        if line.startswith("raceline:"):
            inside = True
            continue
        if inside and (line.startswith((" ", "-")) or not line.strip()):
            continue
        inside = False
        out.append(line)
    return out


HAND_WRITTEN = """\
# my track, typed by hand
name:   hand    # odd spacing, kept
closed: true
centerline:
    - {x: 60.0,  y: 0.0, w_right: 4, w_left: 4}   # four-space indent
    - {x: 54.1,  y: 17.4, w_right: 4, w_left: 4}
    - {x: 37.4,  y: 31.3, w_right: 4, w_left: 4}
    - {x: 13.4,  y: 39.0, w_right: 4, w_left: 4}
    - {x: -13.4,  y: 39.0, w_right: 4, w_left: 4}
    - {x: -37.4,  y: 31.3, w_right: 4, w_left: 4}
    - {x: -54.1,  y: 17.4, w_right: 4, w_left: 4}
    - {x: -60.0,  y: 0.0, w_right: 4, w_left: 4}
    - {x: -54.1,  y: -17.4, w_right: 4, w_left: 4}
    - {x: -37.4,  y: -31.3, w_right: 4, w_left: 4}
    - {x: -13.4,  y: -39.0, w_right: 4, w_left: 4}
    - {x: 13.4,  y: -39.0, w_right: 4, w_left: 4}
    - {x: 37.4,  y: -31.3, w_right: 4, w_left: 4}
    - {x: 54.1,  y: -17.4, w_right: 4, w_left: 4}
raceline:   # an old one, to be replaced
  - {x: 1, y: 1, v: 1}
  - {x: 2, y: 1, v: 1}
  - {x: 2, y: 2, v: 1}

# the source comes last, with its comment
source: 'hand made'   # single quotes kept
"""


def test_write_track_changes_only_the_raceline_block(cli, tmp_path):
    f = tmp_path / "hand.yaml"
    f.write_text(HAND_WRITTEN)
    res = cli("optimize-raceline", f, "--write-track", "--step", "2", "--json")
    assert res.code == ExitStatus.OK, res.err
    after = f.read_text()
    assert _outside_raceline(after) == _outside_raceline(HAND_WRITTEN)
    assert after.startswith("# my track, typed by hand\nname:   hand    # odd spacing, kept\n")
    assert after.endswith("\n# the source comes last, with its comment\nsource: 'hand made'   # single quotes kept\n")
    t = load_track(f)
    assert len(t.raceline) == res.json()["n_points"] and t.source == "hand made"


def test_write_track_appends_a_block_when_there_is_none(cli, tmp_path):
    f = tmp_path / "hand.yaml"
    text = HAND_WRITTEN.split("raceline:")[0].rstrip("\n")  # no final newline either
    f.write_text(text)
    assert cli("optimize-raceline", f, "--write-track", "--step", "2").code == ExitStatus.OK
    after = f.read_text()
    assert after.startswith(text + "\nraceline:")
    assert load_track(f).raceline is not None


def test_write_track_on_a_flow_mapping_file_is_refused_before_the_work(cli, tmp_path, no_solve):
    f = tmp_path / "flow.yaml"
    f.write_text("{name: t, closed: true, centerline: [" + ", ".join(
        f"{{x: {30 * np.cos(t):.3f}, y: {30 * np.sin(t):.3f}, w_right: 3, w_left: 3}}"
        for t in np.linspace(0, 2 * np.pi, 40, endpoint=False)) + "]}\n")
    before = f.read_bytes()
    line = _one_line(cli("optimize-raceline", f, "--write-track"), 2)
    assert "flow mapping" in line and f.read_bytes() == before


def test_write_track_keeps_crlf_line_ends(cli, tmp_path, gp):
    gp.write_bytes(gp.read_bytes().replace(b"\n", b"\r\n"))
    assert cli("optimize-raceline", gp, "--write-track", "--step", "3").code == ExitStatus.OK
    data = gp.read_bytes()
    assert data.count(b"\n") == data.count(b"\r\n") and load_track(gp).raceline is not None


def test_write_track_through_a_symlink(cli, tmp_path, gp):
    link = tmp_path / "link.yaml"
    link.symlink_to(gp)
    assert cli("optimize-raceline", link, "--write-track", "--step", "3").code == ExitStatus.OK
    assert link.is_symlink() and os.readlink(link) == str(gp)
    assert load_track(gp).raceline is not None


# --- 3. overwriting is a choice --------------------------------------------------------
@pytest.mark.parametrize("which", ["import", "optimize-o", "optimize-plot", "show-plot"])
def test_existing_output_needs_force(cli, tmp_path, which, monkeypatch):
    csv = _square_csv(tmp_path / "m.csv")
    out = tmp_path / ("out.png" if "plot" in which else "out.yaml" if which == "import" else "out.csv")
    out.write_bytes(b"precious")
    cmd = {
        "import": ["track", "import", "--tum", csv, "-o", out],
        "optimize-o": ["optimize-raceline", csv, "-o", out, "--step", "5"],
        "optimize-plot": ["optimize-raceline", csv, "--plot", out, "--step", "5"],
        "show-plot": ["track", "show", csv, "--plot", out],
    }[which]
    line = _one_line(cli(*cmd), 2)
    assert str(out) in line and "exists" in line and "add --force" in line
    assert out.read_bytes() == b"precious"
    res = cli(*cmd, "--force")
    assert res.code == ExitStatus.OK, res.err
    assert out.read_bytes() != b"precious"


def test_make_purdue_gp_script_regenerates_the_shipped_file(tmp_path, shared_data):
    repo = Path(__file__).resolve().parents[1]
    work = tmp_path / "repo"
    (work / "tracks").mkdir(parents=True)
    shutil.copy(repo / "tracks" / "purdue-gp.yaml", work / "tracks")
    env = dict(os.environ, PYTHONPATH=str(repo))
    shim = tmp_path / "bin"
    shim.mkdir()
    (shim / "av4ev").write_text(f"#!/bin/sh\nexec {shutil.which('python') or 'python3'} -m av4ev_cli \"$@\"\n")
    (shim / "av4ev").chmod(0o755)
    env["PATH"] = f"{shim}:{env['PATH']}"
    r = subprocess.run(["bash", str(repo / "tracks" / "make-purdue-gp.sh"), str(shared_data / "purdue")],
                       cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == ExitStatus.OK, r.stderr
    assert (work / "tracks" / "purdue-gp.yaml").read_bytes() == (repo / "tracks" / "purdue-gp.yaml").read_bytes()


# --- 4. modes and atomic plots ---------------------------------------------------------
def test_new_output_honours_the_umask_and_a_replaced_one_keeps_its_mode(cli, tmp_path):
    csv = _square_csv(tmp_path / "m.csv")
    out = tmp_path / "m.yaml"
    old = os.umask(0o027)
    try:
        assert cli("track", "import", "--tum", csv, "-o", out).code == ExitStatus.OK
        assert out.stat().st_mode & 0o777 == 0o640
        os.chmod(out, 0o604)
        assert cli("track", "import", "--tum", csv, "-o", out, "--force").code == ExitStatus.OK
        assert out.stat().st_mode & 0o777 == 0o604
    finally:
        os.umask(old)


def test_plot_suffix_checked_before_the_work(cli, gp, tmp_path, no_solve):
    line = _one_line(cli("optimize-raceline", gp, "--plot", tmp_path / "g.yaml"), 2)
    assert "--plot" in line and ".png, .svg or .pdf" in line
    line = _one_line(cli("track", "show", gp, "--plot", tmp_path / "noext"), 2)
    assert "no suffix" in line


@pytest.mark.parametrize("suffix, magic", [(".svg", b"<?xml"), (".pdf", b"%PDF")])
def test_plot_formats(cli, tmp_path, suffix, magic):
    out = tmp_path / f"p{suffix}"
    assert cli("track", "show", "purdue-gp", "--plot", out).code == ExitStatus.OK
    assert out.read_bytes().startswith(magic)


def test_plot_failing_mid_write_keeps_the_old_plot(cli, tmp_path, monkeypatch):
    png = tmp_path / "p.png"
    png.write_bytes(b"old plot")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full)
    line = _one_line(cli("track", "show", "purdue-gp", "--plot", png, "--force"), 1)
    assert "No space left on device" in line and "left as it was" in line and str(png) in line
    assert png.read_bytes() == b"old plot"
    _no_temp_files(tmp_path)


def test_optimize_outputs_are_written_together(cli, tmp_path, gp, monkeypatch):
    """-o, --plot and --write-track: a failure leaves every earlier file as it was."""
    out, png = tmp_path / "rl.csv", tmp_path / "rl.png"
    out.write_text("old csv")
    png.write_bytes(b"old png")
    before = gp.read_bytes()
    real = os.fsync
    calls = []

    def third_fails(fd):
        calls.append(fd)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(files.os, "fsync", third_fails)
    line = _one_line(cli("optimize-raceline", gp, "-o", out, "--plot", png, "--write-track", "--step", "3",
                         "--force"), 1)
    assert "No space left" in line
    assert out.read_text() == "old csv" and png.read_bytes() == b"old png" and gp.read_bytes() == before
    _no_temp_files(tmp_path)


# --- 5. bad paths and full disks -----------------------------------------------------------
@pytest.mark.parametrize("args", [
    ["track", "import", "--tum", "IN", "-o", "/proc/x.yaml"],
    ["optimize-raceline", "IN", "-o", "/proc/x.csv"],
    ["optimize-raceline", "IN", "--plot", "/proc/x.png"],
    ["track", "show", "IN", "--plot", "/proc/x.png"],
    ["track", "import", "--tum", "IN", "-o", "/nonexistent-dir/x.yaml"],
])
def test_unwritable_folder_is_one_line_exit_2(cli, tmp_path, args, no_solve):
    args = [str(_square_csv(tmp_path / "m.csv")) if a == "IN" else a for a in args]
    line = _one_line(cli(*args), 2)
    assert "cannot write in folder" in line or "does not exist" in line


@pytest.fixture
def tiny_tmpfs(tmp_path):
    """A 64 KB tmpfs (needs root and mount); skipped where mounting is not allowed."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != ExitStatus.OK:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def test_full_disk_on_import(cli, tiny_tmpfs):
    out = tiny_tmpfs / "gp.yaml"
    out.write_text("earlier track")
    big = tiny_tmpfs.parent / "big.csv"  # 3000 points: a 200 KB track file, more than the disk holds
    th = np.linspace(0, 2 * np.pi, 3000, endpoint=False)
    big.write_text("\n".join(f"{500 * np.cos(t):.4f},{500 * np.sin(t):.4f},3.0,3.0" for t in th) + "\n")
    line = _one_line(cli("track", "import", "--tum", big, "-o", out, "--force"), 1)
    assert "No space left on device" in line and "left as it was" in line
    assert out.read_text() == "earlier track"
    _no_temp_files(tiny_tmpfs)


def test_full_disk_on_optimize_output_and_plot(cli, tiny_tmpfs, gp):
    (tiny_tmpfs / "filler").write_bytes(b"\0" * 40_000)
    png, csv = tiny_tmpfs / "p.png", tiny_tmpfs / "rl.csv"
    png.write_bytes(b"old")
    line = _one_line(cli("optimize-raceline", gp, "--step", "0.5", "-o", csv, "--plot", png, "--force"), 1)
    assert "No space left on device" in line
    assert png.read_bytes() == b"old" and not csv.exists()
    _no_temp_files(tiny_tmpfs)


# --- 6 (issue 8 part 6): a YAML alias bomb ---------------------------------------------------
def test_alias_bomb_is_refused_fast(cli, tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 12)]
    f = tmp_path / "bomb.yaml"
    f.write_text("\n".join(lines) + "\nname: bomb\n")
    t0 = time.perf_counter()
    line = _one_line(cli("track", "show", f), 2)
    assert time.perf_counter() - t0 < 2.0
    assert "aliases" in line and str(f) in line
