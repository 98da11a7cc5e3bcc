"""The tune spec: the campaign keys plus params and trials; ranges (int, float, log) read; a bad spec, a key that
is no drive config key, lo >= hi, vary, a value the drive config refuses: one line and exit 2, before any run."""

from __future__ import annotations

from pathlib import Path

import pytest

from av4ev_cli.campaign.tune_spec import ParamRange, load_tune_spec
from av4ev_cli.errors import ExitStatus, InputError

BASE = "mode: pursuit\ntracks: [purdue-gp]\nseeds: 0..2\nlaps: 1\ntrials: 3\n"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "gains.yaml"
    path.write_text(text)
    return path


def test_ranges_int_float_and_log(tmp_path: Path) -> None:
    spec = load_tune_spec(write(tmp_path, BASE + "params: {pursuit.kp: [1.0, 3.0], safety.stop_repeats: [1, 5], "
                                                 "pursuit.lmin_m: [0.5, 4, log]}\n"))
    assert spec.seeds == [0, 1, 2] and spec.trials == 3 and spec.vary == {}
    assert spec.ranges() == {"pursuit.kp": ParamRange(1.0, 3.0, False, False),
                             "safety.stop_repeats": ParamRange(1, 5, True, False),
                             "pursuit.lmin_m": ParamRange(0.5, 4, False, True)}


@pytest.mark.parametrize(("params", "said"), [
    ("params: {pursuit.kp: [3.0, 1.0]}", "params: pursuit.kp: expected low < high, got [3.0, 1.0]"),
    ("params: {pursuit.kp: [2.0, 2.0]}", "expected low < high"),
    ("params: {pursuit.kpp: [1.0, 2.0]}", "'pursuit.kpp' is not a drive config key (pursuit has"),
    ("params: {gains.kp: [1.0, 2.0]}", "'gains.kp' is not a drive config key (the drive config has"),
    ("params: {pursuit: [1.0, 2.0]}", "'pursuit' is a section of the drive config"),
    ("params: {pursuit.kp: [1.0, 2.0, lin]}", "the third word of a range is 'log'"),
    ("params: {pursuit.kp: [0.0, 2.0, log]}", "a log range needs low > 0"),
    ("params: {pursuit.kp: [.nan, 2.0]}", "expected a range [low, high]"),
    ("params: {pursuit.kp: [1.0, true]}", "expected a range [low, high]"),
    ("params: {pursuit.kp: [1.0]}", "expected a range [low, high]"),
    ("params: {pursuit.kp: 2.0}", "must be a list"),
    ("params: {}", "params"),
    ("params: {pursuit.kp: [1.0, 2.0]}\nvary: {pursuit.kd: [0.1, 0.2]}", "a tune spec has no vary"),
    ("params: {pursuit.kp: [1.0, 2.0]}\nbackend: kart", "a campaign only runs the simulator"),
    ("params: {pursuit.kp: [1.0, 2.0]}\nsampler: tpe", "sampler: unknown field"),
])
def test_a_bad_spec_is_one_line(tmp_path: Path, params: str, said: str) -> None:
    with pytest.raises(InputError) as exc:
        load_tune_spec(write(tmp_path, BASE + params + "\n"))
    assert said in str(exc.value) and "\n" not in str(exc.value)


def test_without_trials_or_params_is_refused(tmp_path: Path) -> None:
    for text in (BASE.replace("trials: 3\n", "") + "params: {pursuit.kp: [1.0, 2.0]}\n", BASE):
        with pytest.raises(InputError, match="field required|params|trials"):
            load_tune_spec(write(tmp_path, text))


@pytest.mark.parametrize(("params", "said"), [
    ("params: {pursuit.lmin_m: [-1.0, 2.0]}", "gains.yaml: params: pursuit.lmin_m: must be > 0, got -1"),
    ("params: {safety.stop_repeats: [1.0, 4.0]}", "safety.stop_repeats: takes whole numbers"),
    ("params: {sim.camera_latency_s: [0.1, 0.5]}", "sim.camera_latency_s: must be < safety.camera_max_age_s"),
    ("params: {pursuit.kp: [1.0, 2.0]}\ntracks: [nowhere]", "nowhere"),
])
def test_the_cli_refuses_a_bad_spec_in_one_line_with_exit_2_before_any_run(cli, tmp_path: Path, params: str,
                                                                          said: str) -> None:
    text = BASE + params + "\n"
    if "tracks:" in params:
        text = text.replace("tracks: [purdue-gp]\n", "")
    result = cli("tune", write(tmp_path, text))
    assert result.code == ExitStatus.USAGE and said in result.err, result.err
    assert len(result.err.strip().splitlines()) == 1
    assert not (tmp_path / "gains-tune.db").exists()  # refused before the study was made
