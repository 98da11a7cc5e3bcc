"""av4ev tune end to end: real Optuna studies on a small ring (a 12 m circle: a lap is about 13 s simulated, a
second of wall time). On the ring a gain of pursuit.kp above about 2.5 cuts the corner off the track and laps
faster: the constraints must keep such a trial from being the best."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from av4ev_cli.errors import ExitStatus

KP = "params: {pursuit.kp: [1.0, 4.0]}"


def ring(folder: Path, radius_m: float = 12.0, n: int = 80) -> Path:
    """A closed circular track file, 5 m wide, counter-clockwise from (radius, 0)."""
    lines = ['name: "ring"', "closed: true", 'source: "a test ring"', 'license: "CC0-1.0"',
             "origin: {lat: 40.437687525, lon: -86.944410401, alt: 172.91}", "projection: enu", "centerline:"]
    for k in range(n):
        a = 2 * math.pi * k / n
        lines.append(f"  - {{x: {radius_m * math.cos(a):.4f}, y: {radius_m * math.sin(a):.4f}, "
                     "w_right: 2.5, w_left: 2.5}")
    path = folder / "ring.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def spec_text(folder: Path, trials: int, seeds: str = "[0]", params: str = KP, more: str = "") -> str:
    return (f"mode: pursuit\ntracks: [{ring(folder)}]\nseeds: {seeds}\nlaps: 1\n{params}\ntrials: {trials}\n"
            f"{more}")


def write_spec(folder: Path, trials: int, **kw: str) -> Path:
    path = folder / "gains.yaml"
    path.write_text(spec_text(folder, trials, **kw))
    return path


def trials_of(db: Path, name: str = "gains") -> list:
    import optuna

    return optuna.load_study(study_name=name, storage=f"sqlite:///{db}").get_trials()


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    """One study: 4 trials of two seeds each on two workers, the best config and the plot written."""
    from tests.conftest import run_cli

    folder = tmp_path_factory.mktemp("tune")
    spec = write_spec(folder, 4, seeds="[0, 1]")
    result = run_cli(["tune", spec, "--jobs", "2", "-o", folder / "best.yaml", "--plot", folder / "study.png",
                      "--json"], cwd=folder)
    assert result.code == ExitStatus.OK, result.err
    return result.json(), folder


def test_the_trials_are_in_the_sqlite_file_beside_the_spec(tuned: tuple[dict, Path]) -> None:
    report, folder = tuned
    assert report["storage"] == f"sqlite:///{folder / 'gains-tune.db'}" and report["study"] == "gains"
    trials = trials_of(folder / "gains-tune.db")
    assert len(trials) == report["counted"] == report["new"] == 4 and report["complete"] == 4
    for t in trials:
        f = t.user_attrs["av4ev_figures"]
        assert f["runs"] == 2 and f["failed_runs"] == 0 and f["laps"] == 2  # a trial: the spec's runs, 2 seeds
        assert t.values[0] == f["mean_lap_time_s"] and 1.0 <= t.params["pursuit.kp"] <= 4.0


def test_an_off_track_trial_is_infeasible_and_never_the_best(tuned: tuple[dict, Path]) -> None:
    report, folder = tuned
    trials = trials_of(folder / "gains-tune.db")
    off = [t for t in trials if t.user_attrs["av4ev_figures"]["off_track_events"] > 0]
    clean = [t for t in trials if t not in off]
    assert off and clean, [t.params for t in trials]  # the seeded sampler tries both sides of kp 2.5
    assert all(t.constraints["off_track_events"] > 0 for t in off)
    assert all(max(t.constraints.values()) <= 0 for t in clean) and report["feasible"] == len(clean)
    best = report["best"]
    assert best["trial"] == min(clean, key=lambda t: t.values[0]).number and best["off_track_events"] == 0
    assert min(t.values[0] for t in off) < best["mean_lap_time_s"]  # cutting the corner is faster: refused


def test_the_best_config_loads_in_drive_and_reruns_the_trial(cli, tuned: tuple[dict, Path]) -> None:
    from av4ev_cli.drive.drive_config import load_drive_config

    report, folder = tuned
    best, path = report["best"], folder / "best.yaml"
    assert load_drive_config(path).pursuit.kp == best["params"]["pursuit.kp"]  # drive's one loader
    head = path.read_text().split("pursuit:")[0]
    assert f"# trial {best['trial']}: mean lap time {best['mean_lap_time_s']:g} s over 2 laps" in head
    assert "off-track events 0, stops 0" in head and f"least margin {best['least_margin_m']:g} m" in head
    assert "# runs 2 (" in head and "pursuit.kp=" in head
    laps: list[float] = []
    for seed in (0, 1):
        again = cli("drive", "--mode", "pursuit", "--track", folder / "ring.yaml", "--laps", "1", "--seed", seed,
                    "--config", path, "--json", cwd=folder)
        assert again.code == ExitStatus.OK, again.err
        summary = again.json()
        assert summary["off_track_events"] == 0 and not summary["stops"]
        laps += summary["lap_times_s"]
    assert round(sum(laps) / len(laps), 4) == best["mean_lap_time_s"]


def test_the_plot_is_a_png_with_every_panel(tuned: tuple[dict, Path]) -> None:
    report, folder = tuned
    data = (folder / "study.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert report["plot_notes"] == []  # 4 complete trials: history and importance both drawn


def test_a_study_resumes_in_the_same_file_up_to_trials(cli, tmp_path: Path, tuned: tuple[dict, Path]) -> None:
    spec = write_spec(tmp_path, 1)
    first = cli("tune", spec, "--jobs", "1", "--plot", tmp_path / "one.png", "--json")
    assert first.code == ExitStatus.OK, first.err
    assert first.json()["counted"] == 1 and any("importance needs 2" in n for n in first.json()["plot_notes"])
    write_spec(tmp_path, 3)
    again = cli("tune", spec, "--jobs", "1", "--json")
    assert again.code == ExitStatus.OK, again.err
    assert (again.json()["counted"], again.json()["new"]) == (3, 2)
    trials = trials_of(tmp_path / "gains-tune.db")
    assert [t.number for t in trials] == [0, 1, 2]
    # seeded: trial 0 is the other study's trial 0 (the same spec but trials); the resumed ones are new points
    kps = [t.params["pursuit.kp"] for t in trials]
    assert kps[0] == trials_of(tuned[1] / "gains-tune.db")[0].params["pursuit.kp"]
    assert len(set(kps)) == 3
    done = cli("tune", spec, "--jobs", "1", "--json")
    assert done.code == ExitStatus.OK and done.json()["new"] == 0 and done.json()["counted"] == 3


def test_a_resume_on_another_spec_or_objective_is_refused(cli, tmp_path: Path) -> None:
    spec = write_spec(tmp_path, 1)
    assert cli("tune", spec, "--jobs", "1").code == ExitStatus.OK
    write_spec(tmp_path, 2, seeds="[0, 1]")
    other = cli("tune", spec, "--jobs", "1")
    assert other.code == ExitStatus.USAGE and "was run on another spec or base config (differs in seeds)" in other.err
    multi = cli("tune", spec, "--multi", "--jobs", "1")
    assert multi.code == ExitStatus.USAGE and "was made without --multi" in multi.err
    assert len(trials_of(tmp_path / "gains-tune.db")) == 1
    named = cli("tune", spec, "--jobs", "1", "--study", "two-seeds", "--json")  # another study, the same file
    assert named.code == ExitStatus.OK and named.json()["study"] == "two-seeds" and named.json()["counted"] == 2


def test_multi_gives_a_pareto_front_and_writes_its_fastest(cli, tmp_path: Path) -> None:
    spec = write_spec(tmp_path, 4)
    result = cli("tune", spec, "--multi", "--jobs", "1", "-o", tmp_path / "best.yaml", "--plot", tmp_path / "p.png",
                 "--json")
    assert result.code == ExitStatus.OK, result.err
    report = result.json()
    front, trials = report["pareto"], trials_of(tmp_path / "gains-tune.db")
    feasible = [t for t in trials if t.state.name == "COMPLETE" and max(t.constraints.values()) <= 0]
    assert front and {p["trial"] for p in front} <= {t.number for t in feasible}
    for p in front:  # no feasible trial is at least as good on both and better on one
        lap, margin = p["values"]
        assert lap == p["mean_lap_time_s"] and margin == p["least_margin_m"]
        assert not any(t.values[0] <= lap and t.values[1] >= margin and tuple(t.values) != (lap, margin)
                       for t in feasible)
    assert [p["values"][0] for p in front] == sorted(p["values"][0] for p in front)
    assert report["best"]["trial"] == front[0]["trial"]
    assert f"# trial {front[0]['trial']}:" in (tmp_path / "best.yaml").read_text()
    assert "fastest feasible trial of the Pareto front" in (tmp_path / "best.yaml").read_text()
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG" and report["plot_notes"] == []


def test_a_trial_with_no_lap_fails_and_nothing_is_written(cli, tmp_path: Path) -> None:
    spec = write_spec(tmp_path, 2, more="duration_s: 2\n")  # 2 s: no run finishes a lap
    result = cli("tune", spec, "--jobs", "1", "-o", tmp_path / "best.yaml", "--plot", tmp_path / "p.png", "--json")
    assert result.code == ExitStatus.FAILED
    report = result.json()
    assert report["best"] is None and report["output"] is None and not (tmp_path / "best.yaml").exists()
    assert report["counted"] == 2 and report["complete"] == 0
    assert [t.state.name for t in trials_of(tmp_path / "gains-tune.db")] == ["FAIL", "FAIL"]
    assert all(t.user_attrs["failed_because"] == "no run completed a lap" for t in trials_of(tmp_path / "gains-tune.db"))
    assert report["plot_notes"] == ["no complete trial yet: no optimisation history, Pareto front or importance"]
    assert "no feasible trial" in result.err


def test_ctrl_c_keeps_the_finished_trials_and_a_rerun_goes_on(cli, tmp_path: Path, ctrl_c_on_the_third_run) -> None:
    _, give_back = ctrl_c_on_the_third_run
    spec = write_spec(tmp_path, 3)
    result = cli("tune", spec, "--jobs", "1")
    assert result.code == ExitStatus.SIGINT and "2 trials finished here, 2 of 3" in result.err, result.err
    trials = trials_of(tmp_path / "gains-tune.db")
    assert [t.state.name for t in trials] == ["COMPLETE", "COMPLETE", "FAIL"]
    assert trials[2].user_attrs["av4ev_interrupted"] is True
    give_back()
    again = cli("tune", spec, "--jobs", "1", "--json")
    assert again.code == ExitStatus.OK and (again.json()["counted"], again.json()["new"]) == (3, 1)


def test_outputs_follow_the_rules_and_are_checked_before_the_study(cli, tmp_path: Path) -> None:
    spec = write_spec(tmp_path, 1)
    assert cli("tune", spec, "-o", spec).code == ExitStatus.USAGE
    (tmp_path / "old.yaml").write_text("keep\n")
    refused = cli("tune", spec, "-o", tmp_path / "old.yaml")
    assert refused.code == ExitStatus.USAGE and "--force" in refused.err
    assert (tmp_path / "old.yaml").read_text() == "keep\n" and not (tmp_path / "gains-tune.db").exists()
    assert cli("tune", spec, "--plot", tmp_path / "p.jpg").code == ExitStatus.USAGE
    assert cli("tune", spec, "--storage", f"sqlite:///{spec}").code == ExitStatus.USAGE
    (tmp_path / "junk.db").write_text("not a database\n")
    junk = cli("tune", spec, "--storage", f"sqlite:///{tmp_path / 'junk.db'}")
    assert junk.code == ExitStatus.USAGE and "cannot open the Optuna storage" in junk.err
    assert len(junk.err.strip().splitlines()) == 1
    assert cli("tune", spec, "--dask", "tcp://x:1", "--jobs", "2").code == ExitStatus.USAGE


def test_without_the_extra_it_says_how_to_install_it(cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "optuna" else real(name, *a))
    result = cli("tune", write_spec(tmp_path, 1))
    assert result.code == ExitStatus.USAGE and "[campaign]" in result.err and "optuna" in result.err
    assert len(result.err.strip().splitlines()) == 1


def test_the_lines_without_json(cli, tmp_path: Path) -> None:
    result = cli("tune", write_spec(tmp_path, 1), "--jobs", "1", "-o", tmp_path / "b.yaml")
    assert result.code == ExitStatus.OK, result.err
    assert re.search(r"trial 0 \(pursuit\.kp=[\d.]+\): lap [\d.]+ s over 1 laps", result.err)
    assert "1 of 1 trials (1 new)" in result.err and "Best trial:" in result.err
    assert f"wrote {tmp_path / 'b.yaml'}: trial 0" in result.err and result.out == ""


def test_a_batch_runs_its_trials_together_and_ctrl_c_marks_the_whole_batch(cli, tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from av4ev_cli.campaign import executors

    real, seen = executors.run_one, []

    def interrupted_in_the_second_batch(plan, run):
        assert len(plan.combos) == 2 and len(plan.runs()) == 2  # the two trials' runs in one plan
        if len(seen) == 3:
            raise KeyboardInterrupt
        seen.append(plan.combos[run.combo]["pursuit.kp"])
        return real(plan, run)

    spec = write_spec(tmp_path, 4)
    monkeypatch.setattr(executors, "run_one", interrupted_in_the_second_batch)
    result = cli("tune", spec, "--jobs", "1", "--batch", "2")
    assert result.code == ExitStatus.SIGINT, result.err
    trials = trials_of(tmp_path / "gains-tune.db")
    assert [t.state.name for t in trials] == ["COMPLETE", "COMPLETE", "FAIL", "FAIL"]
    assert [t.params["pursuit.kp"] for t in trials[:2]] == seen[:2]
    assert all(t.user_attrs["av4ev_interrupted"] for t in trials[2:])


def test_a_real_ctrl_c_exits_130_soon_and_leaves_no_trial_running(tmp_path: Path) -> None:
    """SIGINT to a tune on two workers: the finished trials stay, the one in progress is failed, not running."""
    import signal
    import subprocess
    import sys
    import time

    import optuna

    from tests.conftest import sigint_default

    spec = write_spec(tmp_path, 40, seeds="[0, 1]")
    proc = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "tune", str(spec), "--jobs", "2"],
                            stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    db, deadline = tmp_path / "gains-tune.db", time.monotonic() + 60

    def asked() -> int:
        try:
            return len(trials_of(db)) if db.exists() else 0
        except KeyError:  # the file is there, the study not yet
            return 0

    while time.monotonic() < deadline and asked() < 2:
        time.sleep(0.2)  # the second trial asked: the first one is stored
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == ExitStatus.SIGINT, err
    assert time.monotonic() - t0 < 15 and "run again to go on" in err
    states = [t.state for t in trials_of(db)]
    assert optuna.trial.TrialState.RUNNING not in states and states.count(optuna.trial.TrialState.COMPLETE) >= 1


@pytest.mark.slow
def test_a_dask_cluster_gives_the_local_trials(cli, tmp_path: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    spec = write_spec(tmp_path, 2, seeds="[0, 1]")
    local = cli("tune", spec, "--jobs", "2", "--storage", f"sqlite:///{tmp_path / 'local.db'}", "--json")
    assert local.code == ExitStatus.OK, local.err
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        on_dask = cli("tune", spec, "--dask", cluster.scheduler_address, "--storage",
                      f"sqlite:///{tmp_path / 'dask.db'}", "--json")
    assert on_dask.code == ExitStatus.OK, on_dask.err
    assert on_dask.json()["best"] == local.json()["best"]
    for a, b in zip(trials_of(tmp_path / "local.db"), trials_of(tmp_path / "dask.db"), strict=True):
        assert (a.params, a.values, a.user_attrs, a.constraints) == (b.params, b.values, b.user_attrs, b.constraints)
