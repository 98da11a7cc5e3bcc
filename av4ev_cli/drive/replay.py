"""``--backend replay``: a log recorded with ``--log-raw`` fed back through the loop, open loop.

The samples (``/raw/imu``, ``/raw/gnss``, ``/mcs/feedback``, ``/camera/image/raw``) come back in the
order and with the timestamps they had, so localisation, perception and the controllers recompute
exactly what they did; the commands go nowhere (they are only logged). There is no ground truth:
the metrics use the EKF pose.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from av4ev_cli.drive.config import DriveConfig, SimConfig
from av4ev_cli.errors import InputError
from av4ev_cli.log.run_log import RAW_IMAGE_TOPIC
from av4ev_cli.sim.sensors import CameraFrame, GnssFix, ImuSample, McsFeedback, Sample

_ORDER = {CameraFrame: 0, GnssFix: 1, ImuSample: 2, McsFeedback: 3}  # the simulator's tie order


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) else math.nan


def read_raw_log(path: Path) -> tuple[list[tuple[float, Sample]], dict[str, str]]:
    """((time the loop got it, sample) in that order, the ``av4ev`` metadata) of a ``--log-raw`` log.

    A camera frame carries its capture time and reached the loop later (its log time); every other
    sample reached the loop at its own time. InputError if the file is not such a log.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from av4ev_cli.log.mcap_read import open_log

    where = str(path)
    out: list[tuple[float, Sample]] = []
    with open_log(path, where) as f:
        try:
            r = make_reader(f, decoder_factories=[DecoderFactory()])
            meta = next((dict(m.metadata) for m in r.iter_metadata() if m.name == "av4ev"), None)
            if meta is None or "t0_ns" not in meta:
                raise InputError("not a log of av4ev drive (no av4ev metadata)", where)
            t0 = int(meta["t0_ns"])
            for _, ch, msg in r.iter_messages(topics=["/raw/imu", "/raw/gnss", "/mcs/feedback"]):
                d = json.loads(msg.data)
                t = float(d["t_s"])
                smp: Sample
                if ch.topic == "/raw/imu":
                    smp = ImuSample(t, _num(d.get("yaw_rad")), _num(d.get("yaw_rate_radps")))
                elif ch.topic == "/raw/gnss":
                    smp = GnssFix(t, _num(d.get("x_m")), _num(d.get("y_m")), _num(d.get("sigma_m")),
                                  str(d.get("quality", "gps")))
                else:
                    smp = McsFeedback(t, _num(d.get("speed_mps")), _num(d.get("steer_deg")))
                out.append((t, smp))
            for _, _, msg, img in r.iter_decoded_messages(topics=[RAW_IMAGE_TOPIC]):
                a = np.frombuffer(img.data, np.uint8).reshape(img.height, img.step)[:, : 3 * img.width]
                stamp = img.timestamp.seconds * 1_000_000_000 + img.timestamp.nanos
                frame = CameraFrame((stamp - t0) / 1e9, a.reshape(img.height, img.width, 3).copy())
                out.append(((msg.log_time - t0) / 1e9, frame))
        except InputError:
            raise
        except (McapError, ValueError, KeyError, EOFError) as exc:
            raise InputError(f"cannot read the log: {type(exc).__name__}: {exc}", where) from None
    if not any(isinstance(s, (ImuSample, GnssFix)) for _, s in out):
        raise InputError("the log has no raw inputs; record it with av4ev drive --log-raw", where)
    out.sort(key=lambda ts: (ts[0], _ORDER[type(ts[1])]))
    return out, meta


class ReplayBackend:
    """Hands the recorded samples to the loop tick by tick; ``send`` only counts."""

    name = "replay"

    def __init__(self, samples: list[tuple[float, Sample]], cfg: SimConfig) -> None:
        self.samples = samples
        self.cfg = cfg
        self.i = 0
        self.sent = 0
        self.end_s = samples[-1][0] if samples else 0.0

    def advance(self, t_s: float) -> list[Sample]:
        j = self.i
        n = len(self.samples)
        while j < n and self.samples[j][0] <= t_s + 1e-9:
            j += 1
        out, self.i = [s for _, s in self.samples[self.i:j]], j
        return out

    def send(self, steer_deg: float, speed_mps: float) -> None:
        self.sent += 1

    def close(self) -> None:
        pass


def recorded_config(meta: dict[str, str]) -> DriveConfig | None:
    """The drive config a log was recorded with (its metadata), or None."""
    from av4ev_cli.config import validate

    text = meta.get("config_json")
    if not text:
        return None
    return validate(DriveConfig, json.loads(text), "config_json")
