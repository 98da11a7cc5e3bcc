"""Every channel of the drive's log by the viewer's rules (issue 22, items 1 and 9).

``viewer_fields`` mirrors Foxglove Studio 1.48's ``parseJsonSchema`` (the open-source viewer: a JSON channel's
schema must be ``"type": "object"`` with ``properties``, each property one ``type`` of boolean, string,
number, integer, object with properties or array with typed items; anything else is refused and the channel
dropped). A protobuf channel's schema must be a FileDescriptorSet that holds its message. Then every message of
every JSON channel must have only declared fields, each of its declared type (null only for numbers: NaN and
inf are written as null).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from av4ev_cli.errors import ExitStatus
from av4ev_cli.log.channel_schemas import NTRIP_TOPIC, json_schema

Kind = str | dict[str, Any] | list[Any]  # a JSON type name, an object's fields, [an array's item kind]
SCALARS = ("boolean", "string", "number", "integer")


class Refused(Exception):
    """What the viewer would say on the schema."""


def _item_kind(items: Any, where: str) -> Kind:
    kind = items.get("type") if isinstance(items, dict) else None
    if kind in SCALARS:
        if kind == "string" and items.get("contentEncoding") is not None:
            raise Refused(f"unsupported contentEncoding for array item {where}")
        return str(kind)
    if kind == "object":
        return viewer_fields(items, where)
    raise Refused(f"unsupported type {kind!r} for array item {where}")


def viewer_fields(schema: Any, where: str = "") -> dict[str, Kind]:
    """The fields the viewer makes of ``schema`` (field -> kind), or Refused as parseJsonSchema throws."""
    if not isinstance(schema, dict) or schema.get("type") != "object":
        raise Refused(f'expected "type": "object" for {where or "the schema"}')
    properties = schema.get("properties")
    if not isinstance(properties, dict):
        raise Refused(f"{where or 'the schema'}: Cannot convert undefined or null to object (no properties)")
    out: dict[str, Kind] = {}
    for name, field in properties.items():
        path = f"{where}.{name}".lstrip(".")
        kind = field.get("type") if isinstance(field, dict) else None
        if kind in SCALARS:
            if kind == "string" and field.get("contentEncoding") not in (None, "base64"):
                raise Refused(f"unsupported contentEncoding in {path}")
            out[name] = str(kind)
        elif kind == "object":
            out[name] = viewer_fields(field, path)
        elif kind == "array":
            out[name] = [_item_kind(field.get("items"), path)]
        else:
            raise Refused(f"unsupported type {json.dumps(kind)} for {path}")
    return out


def _fits(value: Any, kind: Kind, where: str) -> None:
    """``value`` is of ``kind`` (null only where a number is declared)."""
    if isinstance(kind, dict):
        assert isinstance(value, dict), where
        assert set(value) <= set(kind), f"{where}: undeclared {sorted(set(value) - set(kind))}"
        for name, item in value.items():
            _fits(item, kind[name], f"{where}.{name}")
    elif isinstance(kind, list):
        assert isinstance(value, list), where
        for i, item in enumerate(value):
            _fits(item, kind[0], f"{where}[{i}]")
    elif kind == "number":
        assert value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)), (where, value)
    elif kind == "integer":
        assert isinstance(value, int) and not isinstance(value, bool), (where, value)
    else:
        assert isinstance(value, {"boolean": bool, "string": str}[kind]), (where, value)


def check_log(path: Path) -> dict[str, int]:
    """Every channel of ``path`` passes the viewer's rules and every JSON message fits; topic -> messages."""
    from google.protobuf import descriptor_pb2, descriptor_pool
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        fields: dict[int, dict[str, Kind]] = {}
        for cid, channel in summary.channels.items():
            schema = summary.schemas[channel.schema_id]
            if channel.message_encoding == "json":
                assert schema.encoding == "jsonschema", channel.topic
                fields[cid] = viewer_fields(json.loads(schema.data), channel.topic)
            else:
                assert (channel.message_encoding, schema.encoding) == ("protobuf", "protobuf"), channel.topic
                pool = descriptor_pool.DescriptorPool()
                for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                    pool.Add(file)
                assert pool.FindMessageTypeByName(schema.name).fields, channel.topic
        counts: dict[str, int] = {}
        for _, channel, message in reader.iter_messages(topics=[summary.channels[c].topic for c in fields]):
            _fits(json.loads(message.data), fields[channel.id], channel.topic)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def test_the_checker_refuses_what_the_viewer_refuses():
    for bad in ({"type": "object"}, {"type": "object", "properties": {"x": {"type": ["number", "null"]}}},
                {"type": "object", "properties": {"x": {"type": "null"}}},
                {"type": "object", "properties": {"a": {"type": "object"}}},
                {"type": "object", "properties": {"a": {"type": "array", "items": {}}}}, {"type": "array"}):
        with pytest.raises(Refused):
            viewer_fields(bad)
    assert viewer_fields({"type": "object", "properties": {"a": {"type": "array", "items": {"type": "string"}},
                                                           "o": {"type": "object", "properties": {}}}}) == \
        {"a": ["string"], "o": {}}
    with pytest.raises(AssertionError):
        _fits({"x": None}, {"x": "boolean"}, "m")  # null only for numbers
    with pytest.raises(AssertionError):
        _fits({"x": 1.0, "y": 2.0}, {"x": "number"}, "m")  # an undeclared field


PURSUIT_JSON = {"/drive/command", "/mcs/feedback", "/drive/watchdog", "/drive/timing", "/sim/truth", "/lap", "/lap/delta"}


@pytest.mark.parametrize("case", [
    ("pursuit", ["--sim-fault", "gnss-dropout@1:1", "--sim-fault", "sensor-nan@3.5:0.2"], set()),
    ("reactive", ["--sim-fault", "camera-freeze@0.5:0.5"], set()),
    ("pursuit", ["--log-raw", "--sim-fault", "sensor-nan@1:0.3"], {"/raw/imu", "/raw/gnss"}),
    ("reactive", ["--log-raw"], {"/raw/imu", "/raw/gnss"}),
], ids=["pursuit", "reactive", "pursuit-raw", "reactive-raw"])
def test_every_channel_of_a_drive_log_is_complete(cli, tmp_path, case):
    mode, extra, raw_topics = case
    log = tmp_path / "run.mcap"
    r = cli("drive", "--mode", mode, "--duration", "5" if mode == "pursuit" else "2", *extra, "--log", log, "--json")
    assert r.code == ExitStatus.OK, r.err
    counts = check_log(log)
    assert set(counts) == PURSUIT_JSON | raw_topics, counts
    if "--log-raw" not in extra:
        assert r.json()["stops"], "the fault should have stopped the kart (stop, resume on /drive/watchdog)"
    if "sensor-nan@1:0.3" in extra:  # NaN readings: null where a number is declared
        from av4ev_cli.log.mcap_log import read_mcap

        assert any(m.payload["yaw_rad"] is None for m in read_mcap(log, topics=("/raw/imu",)))


def test_the_ages_are_the_sensors_the_run_watches(cli, tmp_path):
    for mode, sensors in (("pursuit", {"gnss", "mcs"}), ("reactive", {"camera", "mcs"})):
        log = tmp_path / f"{mode}.mcap"
        assert cli("drive", "--mode", mode, "--duration", "0.5", "--log", log).code == ExitStatus.OK
        from av4ev_cli.log.mcap_log import read_mcap

        timing = [m.payload for m in read_mcap(log, topics=("/drive/timing",))]
        assert timing and all(set(t["ages_s"]) == sensors for t in timing)
        from mcap.reader import make_reader

        with open(log, "rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None
        schema = next(summary.schemas[c.schema_id] for c in summary.channels.values() if c.topic == "/drive/timing")
        assert set(json.loads(schema.data)["properties"]["ages_s"]["properties"]) == sensors


def test_an_ntrip_log_on_the_kart_is_complete(tmp_path):
    """The kart's pursuit log with --ntrip: the heading watched too, and the caster's events."""
    from av4ev_cli.log.run_log import RunLog

    log = RunLog(tmp_path / "kart.mcap", {"mode": "pursuit"}, t0_ns=0, extra_topics=(NTRIP_TOPIC,),
                 sensors=("gnss", "mcs", "heading"))
    try:
        log.record(NTRIP_TOPIC, 1.0, {"kind": "disconnected", "message": "NTRIP caster:2101/M lost; reconnecting"})
        log.record("/drive/timing", 1.0, {"latency_ms": 1.5, "period_ms": 20.0,
                                          "ages_s": {"gnss": 0.1, "mcs": float("inf"), "heading": 0.02}})
        log.record("/drive/watchdog", 2.0, {"event": "exit", "stops_sent": 5, "steer_deg": -3.0})
    finally:
        log.close()
    assert check_log(tmp_path / "kart.mcap") == {NTRIP_TOPIC: 1, "/drive/timing": 1, "/drive/watchdog": 1}
    assert set(json_schema("/drive/timing", ("gnss", "mcs", "heading"))["properties"]["ages_s"]["properties"]) == \
        {"gnss", "mcs", "heading"}
