"""The keys that left the simulator's config: the camera and the log image rate in the drive config, the
footprint's rear overhang in the vehicle file. Same values, same defaults; an old key in a user's config is
one line naming the new key (exit 2); an old log's recorded config is migrated and replays as it did."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import REPO

from av4ev_cli.drive.drive_config import DriveConfig, load_drive_config, migrate_recorded
from av4ev_cli.drive.replay import load_raw_log, recorded_config
from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.vehicle import load_vehicle

OLD_KEYS = {"camera_fps": "camera.rate_hz", "camera_width_px": "camera.width_px",
            "camera_height_px": "camera.height_px", "image_log_hz": "log.image_hz"}


def test_the_moved_values_and_defaults_are_todays():
    cfg = DriveConfig()
    assert (cfg.camera.rate_hz, cfg.camera.width_px, cfg.camera.height_px, cfg.log.image_hz) == (30.0, 640, 360, 2.0)
    assert set(cfg.sim.model_dump()) == {  # the simulator keeps its sensor models and its start only
        "gnss_rate_hz", "gnss_sigma_m", "gnss_float_sigma_m", "imu_rate_hz", "imu_yaw_sigma_rad",
        "imu_rate_sigma_radps", "imu_rate_bias_radps", "wheel_sigma_mps", "mcs_rate_hz", "camera_noise_sigma",
        "camera_latency_s", "start_offset_m"}
    kart = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    assert (kart.length_m, kart.width_m, kart.rear_overhang_m) == (2.0, 1.32, 0.35)
    assert "ESTIMATED" in (REPO / "calibrations" / "av4ev-gokart.yaml").read_text().split("rear_overhang_m")[1][:120]
    other = load_vehicle(REPO / "calibrations" / "race-car.yaml")  # a file without the key: today's 0.35
    assert other.rear_overhang_m == 0.35


def test_an_overhang_longer_than_the_vehicle_is_refused(tmp_path):
    text = (REPO / "calibrations" / "av4ev-gokart.yaml").read_text()
    p = tmp_path / "v.yaml"
    p.write_text(text.replace("rear_overhang_m: 0.35", "rear_overhang_m: 2.5"))
    with pytest.raises(InputError, match=r"rear_overhang_m \(2.5\) must not exceed length_m \(2.0\)"):
        load_vehicle(p)


@pytest.mark.parametrize("old, new", sorted(OLD_KEYS.items()))
def test_an_old_key_is_refused_naming_the_new_one(tmp_path, cli, old, new):
    p = tmp_path / "old.yaml"
    p.write_text(f"sim:\n  gnss_rate_hz: 10.0\n  {old}: 30\n")
    with pytest.raises(InputError, match=f"sim.{old} has moved: use {new}"):
        load_drive_config(p)
    r = cli("drive", "--mode", "pursuit", "--duration", "1", "--config", p, "--log", tmp_path / "x.mcap")
    assert r.code == ExitStatus.USAGE and "Traceback" not in r.err
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and f"sim.{old} has moved: use {new}" in lines[0] and str(p) in lines[0]
    assert not (tmp_path / "x.mcap").exists()


def test_the_old_overhang_key_points_to_the_vehicle_file(tmp_path, cli):
    p = tmp_path / "old.yaml"
    p.write_text("sim: {rear_overhang_m: 0.35}\n")
    r = cli("drive", "--mode", "pursuit", "--duration", "1", "--config", p)
    assert r.code == ExitStatus.USAGE
    assert "sim.rear_overhang_m has moved to the vehicle file: use rear_overhang_m there" in r.err
    assert len([ln for ln in r.err.splitlines() if ln.strip()]) == 1


def _old_config(rate_hz: float = 30.0, image_hz: float = 2.0) -> dict:
    """A config as logs recorded it before the move: the camera and footprint keys in ``sim``."""
    data = DriveConfig().model_dump()
    camera = data.pop("camera")
    del data["log"]
    data["sim"].update(camera_width_px=camera["width_px"], camera_height_px=camera["height_px"], camera_fps=rate_hz,
                       image_log_hz=image_hz, rear_overhang_m=0.35)
    return data


def test_an_old_recorded_config_is_migrated_silently():
    old = _old_config(rate_hz=15.0, image_hz=1.0)
    cfg = recorded_config({"config_json": json.dumps(old)})
    assert cfg is not None and (cfg.camera.rate_hz, cfg.log.image_hz) == (15.0, 1.0)
    assert cfg.sim == DriveConfig().sim and cfg.camera.width_px == 640
    assert recorded_config({"config_json": json.dumps(_old_config())}) == DriveConfig()
    assert migrate_recorded(DriveConfig().model_dump()) == DriveConfig().model_dump()  # a new log: as it is
    assert "camera_fps" in old["sim"]  # the caller's data is left as it was


def _rewrite_config(src: Path, dst: Path, config: dict) -> None:
    """A copy of an MCAP log with another ``config_json`` in its av4ev metadata (every message kept)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as f, open(dst, "wb") as out:
        r = make_reader(f)
        w = Writer(out)
        w.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, ch, msg in r.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if ch.id not in channels:
                channels[ch.id] = w.register_channel(ch.topic, ch.message_encoding,
                                                     schemas.get(ch.schema_id, 0), ch.metadata)
            w.add_message(channels[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        for m in r.iter_metadata():
            meta = dict(m.metadata)
            if m.name == "av4ev":
                meta["config_json"] = json.dumps(config)
            w.add_metadata(m.name, meta)
        w.finish()


def _commands(path: Path) -> list[dict]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/drive/command"])]


def test_an_old_log_replays_with_its_config(tmp_path, cli):
    """A --log-raw log whose recorded config has the old keys replays to the same commands, with no warning."""
    raw, old, again = tmp_path / "raw.mcap", tmp_path / "old.mcap", tmp_path / "again.mcap"
    r = cli("drive", "--mode", "reactive", "--duration", "1", "--log-raw", "--log", raw, "--seed", "4", "--json")
    assert r.code == ExitStatus.OK, r.err
    _rewrite_config(raw, old, _old_config())
    assert "camera_fps" in load_raw_log(old).meta["config_json"]
    p = cli("drive", "--mode", "reactive", "--backend", "replay", "--input", old, "--log", again, "--json")
    assert p.code == ExitStatus.OK, p.err
    assert p.err.strip() == ""  # migrated silently
    a, b = _commands(raw), _commands(again)
    assert len(a) == len(b) > 20 and a == b
