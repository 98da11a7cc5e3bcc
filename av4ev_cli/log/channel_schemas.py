"""The JSON channels of the drive's log and their JSON Schemas (docs/drive.md, "The log").

A viewer builds its message types from the schema: Foxglove (Studio 1.48's ``parseJsonSchema``, Lichtblick)
wants ``"type": "object"`` with every field in ``properties`` and one ``type`` per field (``boolean``,
``string``, ``number``, ``integer``, ``object`` with its own ``properties``, ``array`` with typed ``items``);
a bare ``{"type": "object"}`` is refused and the channel never reaches a plot. A number that is NaN or inf
at run time is written as null (:func:`av4ev_cli.jsonsafe.finite_json`) and still declared ``number``: the
viewer takes no ``"null"`` type and no list of types.

Every message carries ``t_s``, the loop's clock (s). ``/drive/timing``'s ``ages_s`` holds one age per
sensor the run's watchdog watches (:func:`av4ev_cli.drive.safety.watched_sensors`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

SENSORS = ("gnss", "camera", "mcs", "heading")  # every sensor a watchdog may watch
DRIVE_TOPICS = ("/drive/command", "/mcs/feedback", "/drive/watchdog", "/drive/timing", "/sim/truth", "/lap",
                "/lap/delta")
LAP_TOPIC, DELTA_TOPIC = "/lap", "/lap/delta"  # lap and sector completions; the judged pose on the lap, each tick
RAW_TOPICS = ("/raw/imu", "/raw/gnss")  # --log-raw only
NTRIP_TOPIC = "/ntrip/event"  # the caster's drops and reconnects (--ntrip on the kart)

Field = dict[str, Any]


def _number(description: str) -> Field:
    return {"type": "number", "description": description}


def _string(description: str) -> Field:
    return {"type": "string", "description": description}


T_S = _number("loop time (s)")


@dataclass(frozen=True)
class JsonChannel:
    """One JSON channel: its schema name and its fields (name -> JSON Schema of the field)."""

    schema_name: str
    fields: dict[str, Field]


CHANNELS: dict[str, JsonChannel] = {
    "/drive/command": JsonChannel("av4ev.DriveCommand", {
        "t_s": T_S, "steer_deg": _number("steering-shaft angle sent (deg, left +)"),
        "speed_mps": _number("speed sent (m/s)"),
        "stopped": {"type": "boolean", "description": "a safety stop is held"}}),
    "/mcs/feedback": JsonChannel("av4ev.McsFeedback", {
        "t_s": T_S, "speed_mps": _number("measured wheel speed (m/s)"),
        "steer_deg": _number("measured steering-shaft angle (deg, left +)")}),
    "/drive/watchdog": JsonChannel("av4ev.WatchdogEvent", {
        "t_s": T_S, "event": _string("stop, resume or exit"),
        "causes": {"type": "array", "items": {"type": "string"}, "description": "why the kart stops (stop)"},
        "stops_sent": {"type": "integer", "description": "stop commands sent on the way out (exit)"},
        "steer_deg": _number("steering held by those stops (deg, exit)")}),
    "/drive/timing": JsonChannel("av4ev.LoopTiming", {
        "t_s": T_S, "latency_ms": _number("sensor handling to command (ms)"),
        "period_ms": _number("the tick's period (ms)")}),  # + ages_s, per run: timing_fields()
    "/sim/truth": JsonChannel("av4ev.SimTruth", {
        "t_s": T_S, "x_m": _number("true rear-axle x, local ENU (m)"), "y_m": _number("true rear-axle y (m)"),
        "yaw_rad": _number("true yaw, CCW from east (rad)"), "speed_mps": _number("true speed (m/s)"),
        "xte_m": _number("cross-track error against the race line (m)")}),
    "/raw/imu": JsonChannel("av4ev.RawImu", {
        "t_s": T_S, "yaw_rad": _number("IMU yaw, CCW from east (rad)"),
        "yaw_rate_radps": _number("yaw rate, CCW + (rad/s)")}),
    "/raw/gnss": JsonChannel("av4ev.RawGnss", {
        "t_s": T_S, "x_m": _number("antenna x, local ENU (m)"), "y_m": _number("antenna y (m)"),
        "sigma_m": _number("1-sigma per axis (m)"), "quality": _string("rtk-fixed, rtk-float or gps")}),
    "/lap": JsonChannel("av4ev.LapEvent", {
        "t_s": T_S, "event": _string("start (timing of lap 1 starts), sector (a sector ends) or lap (a lap ends)"),
        "lap": {"type": "integer", "description": "the lap (1 = the first timed lap)"},
        "sector": {"type": "integer", "description": "the sector that ended (1 = the first; sector and lap)"},
        "time_s": _number("the sector's or the lap's time (s); start: the out-lap's time, 0 for a standing start"),
        "interpolated": {"type": "boolean", "description": "timed by interpolation over a gap in the poses"}}),
    "/lap/delta": JsonChannel("av4ev.LapDelta", {
        "t_s": T_S, "lap": {"type": "integer", "description": "the lap under way (0: the out-lap)"},
        "progress_m": _number("arc length of the judged pose's nearest centre-line point (m): the lap rule's input"),
        "distance_m": _number("distance along the race line into the lap (m)"),
        "x_m": _number("judged rear-axle x, local ENU (m)"), "y_m": _number("judged rear-axle y (m)"),
        "speed_mps": _number("judged speed (m/s)"),
        "lateral_m": _number("offset from the race line (m, left +)"),
        "delta_best_s": _number("predicted delta against the best lap so far (s, + is slower; null: none yet)"),
        "delta_plan_s": _number("predicted delta against the plan, the race line's speeds (s, + is slower)")}),
    NTRIP_TOPIC: JsonChannel("av4ev.NtripEvent", {
        "t_s": T_S, "kind": _string("disconnected, reconnected or note"), "message": _string("what happened")}),
}


def timing_fields(sensors: Sequence[str]) -> dict[str, Field]:
    """``/drive/timing``'s fields with ``ages_s``: the age (s) of each watched sensor's last fresh sample."""
    ages = {"type": "object", "description": "age of each watched sensor's last fresh sample (s)",
            "properties": {sensor: _number(f"{sensor} age (s)") for sensor in sensors}}
    return {**CHANNELS["/drive/timing"].fields, "ages_s": ages}


def json_schema(topic: str, sensors: Sequence[str] = SENSORS) -> dict[str, Any]:
    """The JSON Schema of ``topic`` (one of :data:`CHANNELS`); ``sensors``: the run's watched sensors."""
    channel = CHANNELS[topic]
    fields = timing_fields(sensors) if topic == "/drive/timing" else channel.fields
    return {"title": channel.schema_name, "type": "object", "properties": fields}


def schema_bytes(topic: str, sensors: Sequence[str] = SENSORS) -> bytes:
    """:func:`json_schema` as the bytes an MCAP schema record (and the live server) carries."""
    return json.dumps(json_schema(topic, sensors), separators=(",", ":")).encode()
