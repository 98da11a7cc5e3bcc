"""The campaign spec: the issue's example reads, bad specs are refused in one line with exit 2, and a spec naming
the kart or a device is refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from av4ev_cli.campaign.spec import CampaignSpec, load_spec, scenario_faults
from av4ev_cli.errors import ExitStatus, InputError

EXAMPLE = """\
mode: pursuit                # or reactive
tracks: [purdue-gp]          # names or files
seeds: 0..99                 # a range, or a list
faults: [none, gnss-dropout@20:2, camera-freeze@30:0.5]
laps: 3
vary: {pursuit.kp: [1.5, 2.0, 2.5]}   # a grid; optional
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    return path


def test_the_issue_example_reads(tmp_path: Path) -> None:
    spec = load_spec(write(tmp_path, EXAMPLE))
    assert spec.seeds == list(range(100))
    assert spec.faults == ["none", "gnss-dropout@20:2", "camera-freeze@30:0.5"]
    assert spec.grid() == [{"pursuit.kp": 1.5}, {"pursuit.kp": 2.0}, {"pursuit.kp": 2.5}]
    assert scenario_faults("none") == () and scenario_faults("gnss-dropout@1:2+imu-bias@3:0.1") == (
        "gnss-dropout@1:2", "imu-bias@3:0.1")


def test_a_list_of_seeds_and_a_two_key_grid() -> None:
    spec = CampaignSpec.model_validate({"mode": "reactive", "tracks": ["purdue-gp"], "seeds": [3, 7],
                                        "vary": {"pursuit.kp": [1.0, 2.0], "ftg.eps_m": [2.0, 3.0, 4.0]}})
    assert spec.seeds == [3, 7] and len(spec.grid()) == 6


@pytest.mark.parametrize(("line", "expect"), [
    ("colour: red", "colour"),
    ("backend: kart", "only runs the simulator"),
    ("mcs_port: /dev/ttyUSB0", "only runs the simulator"),
    ("gpsd: localhost:2947", "only runs the simulator"),
])
def test_unknown_and_device_keys_are_refused(tmp_path: Path, line: str, expect: str) -> None:
    with pytest.raises(InputError) as err:
        load_spec(write(tmp_path, EXAMPLE + line + "\n"))
    assert expect in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(("old", "new", "expect"), [
    ("seeds: 0..99", "seeds: 9..3", "A <= B"),
    ("seeds: 0..99", "seeds: ten", "range A..B"),
    ("seeds: 0..99", "seeds: [1, 1]", "twice"),
    ("seeds: 0..99", "seeds: [-1]", "seeds"),
    ("faults: [none, gnss-dropout@20:2, camera-freeze@30:0.5]", "faults: [gnss-dropout@x:2]", "T and D"),
    ("faults: [none, gnss-dropout@20:2, camera-freeze@30:0.5]", "faults: [warp-drive@1:2]", "KIND@T:D"),
    ("tracks: [purdue-gp]", "tracks: [/dev/ttyUSB0]", "only runs the simulator"),
    ("tracks: [purdue-gp]", "tracks: [purdue-gp, purdue-gp]", "twice"),
    ("mode: pursuit", "mode: kart", "mode"),
    ("laps: 3", "laps: .nan", "laps"),
])
def test_bad_values_are_refused(tmp_path: Path, old: str, new: str, expect: str) -> None:
    with pytest.raises(InputError) as err:
        load_spec(write(tmp_path, EXAMPLE.replace(old, new)))
    assert expect in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("text", ["", "mode: [", "- 1\n- 2\n", "\x00\x01garbage"])
def test_empty_truncated_and_garbage_specs_exit_2(cli, tmp_path: Path, text: str) -> None:
    result = cli("campaign", write(tmp_path, text))
    assert result.code == ExitStatus.USAGE
    assert len(result.err.strip().splitlines()) == 1 and "Traceback" not in result.err


def test_a_vary_key_that_is_no_config_key_exits_2(cli, tmp_path: Path) -> None:
    result = cli("campaign", write(tmp_path, EXAMPLE.replace("pursuit.kp", "pursuit.kpp")))
    assert result.code == ExitStatus.USAGE and "vary" in result.err and "kpp" in result.err


def test_an_unknown_track_exits_2(cli, tmp_path: Path) -> None:
    result = cli("campaign", write(tmp_path, EXAMPLE.replace("[purdue-gp]", "[nowhere-gp]")))
    assert result.code == ExitStatus.USAGE and "nowhere-gp" in result.err
