"""Shared test helpers: run the CLI in-process with a swapped Environment."""

from __future__ import annotations

import io
import json
import signal
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from av4ev_cli.cli.app import main
from av4ev_cli.cli.env import Environment, use_env

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
if not SHARED.is_dir():  # CI lays shared/ beside the clone
    for cand in (REPO.parent.parent / "shared" / "data", Path("/work/shared/data")):
        if cand.is_dir():
            SHARED = cand
            break


@dataclass
class Result:
    code: int
    out: str
    err: str

    def json(self) -> dict:
        lines = [ln for ln in self.out.splitlines() if ln.strip()]
        assert len(lines) == 1, f"expected one JSON line on stdout, got {self.out!r}"
        return json.loads(lines[0])


def sigint_default() -> None:
    """``preexec_fn`` for a child that is sent SIGINT: a shell runs background jobs with SIGINT
    ignored, Python then keeps it ignored, and the child would never see the Ctrl-C under test."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run_cli(args: list[str], cwd: Path | None = None, config_dir: Path | None = None, stdin: str | None = None) -> Result:
    """Run ``av4ev ARGS`` in-process; returns exit code, stdout and stderr text.

    ``stdin``: what the operator types at a terminal (the prompts then ask); None: no terminal, empty input.
    """
    out, err = io.StringIO(), io.StringIO()
    env = Environment(stdout=out, stderr=err, cwd=cwd, config_dir=config_dir or Path("/nonexistent-av4ev-config"),
                      stderr_isatty=False, stdin=io.StringIO(stdin or ""), stdin_isatty=stdin is not None)
    with use_env(env):
        code = main([str(a) for a in args])
    return Result(code, out.getvalue(), err.getvalue())


@pytest.fixture
def cli(tmp_path: Path):
    """``cli(*args)`` runs av4ev in-process from ``tmp_path`` (so ./tracks is empty); ``stdin="yes\\n"``
    answers the prompts as an operator at a terminal would."""

    def _run(*args: object, cwd: Path | None = None, stdin: str | None = None) -> Result:
        return run_cli([str(a) for a in args], cwd=cwd or tmp_path, stdin=stdin)

    return _run


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED.is_dir():
        pytest.skip("../shared/data not found")
    return SHARED


def kart_config(*, pose: bool = False, imu_heading_offset_deg: float = 137.0, **kw: object) -> dict:
    """EmulatorConfig fields for the shipped vehicle (its plant); ``pose``: with the GNSS and BNO055 ptys, the
    kart on purdue-gp's start line. ``kw`` adds or overrides fields."""
    from av4ev_cli.emulate.emulator import pose_sensors
    from av4ev_cli.plant import PlantParams
    from av4ev_cli.track import load_track
    from av4ev_cli.vehicle import load_vehicle

    veh = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    out: dict = {"params": PlantParams.from_vehicle(veh)}
    if pose:
        track = load_track(REPO / "tracks" / "purdue-gp.yaml")
        out.update(pose_sensors(track, veh, gnss=True, imu=True, imu_heading_offset_deg=imu_heading_offset_deg))
    out.update(kw)
    return out


@pytest.fixture
def kart():
    """Start emulators (``kart(**EmulatorConfig fields)``, see :func:`kart_config`) in threads of the test
    process; all are closed after."""
    import threading

    from av4ev_cli.emulate.emulator import Emulator, EmulatorConfig
    from av4ev_cli.links.dbc import load_dbc

    started: list[tuple[Emulator, threading.Event, threading.Thread]] = []

    def _start(**kw) -> Emulator:
        emu = Emulator(EmulatorConfig(**kw), load_dbc())
        emu.start()
        stop = threading.Event()
        th = threading.Thread(target=emu.run, args=(stop,), daemon=True)
        th.start()
        started.append((emu, stop, th))
        return emu

    yield _start
    for emu, stop, th in started:
        stop.set()
        th.join(5)
        emu.close()


@pytest.fixture
def ctrl_c_on_the_third_run(monkeypatch: pytest.MonkeyPatch) -> tuple[list[int], Callable[[], None]]:
    """In-process runs (``--jobs 1``) raise KeyboardInterrupt when the third starts: (the runs finished before,
    a function that gives the real runs back)."""
    from av4ev_cli.campaign import executors

    real, seen = executors.run_one, []

    def interrupted_on_the_third(plan, run):
        if len(seen) == 2:
            raise KeyboardInterrupt
        seen.append(run.index)
        return real(plan, run)

    monkeypatch.setattr(executors, "run_one", interrupted_on_the_third)
    return seen, lambda: monkeypatch.setattr(executors, "run_one", real)
