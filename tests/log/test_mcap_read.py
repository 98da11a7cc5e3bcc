"""The shared MCAP reader on a small log written with the Foxglove SDK (protobuf + JSON channels), whole and cut."""

from __future__ import annotations

import json

import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.log.mcap_read import Decoders, Scan, Tail, messages, metadata_of, open_log, summary_of

N = 400


def _write(path) -> None:
    import foxglove
    from foxglove.channels import LocationFixChannel
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions
    from foxglove.messages import LocationFix

    ctx = foxglove.Context()
    w = foxglove.open_mcap(str(path), allow_overwrite=True, context=ctx,
                           writer_options=MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=4096))
    fix = LocationFixChannel("/gnss/fix", context=ctx)
    js = foxglove.Channel("/drive/command", schema=foxglove.Schema(name="av4ev.DriveCommand", encoding="jsonschema",
                                                                    data=b'{"type": "object"}'),
                          message_encoding="json", context=ctx)
    w.write_metadata("av4ev", {"mode": "pursuit"})
    for i in range(N):
        t = 1_000_000_000 + i * 100_000_000
        fix.log(LocationFix(latitude=40.0 + i * 1e-6, longitude=-86.9, altitude=170.0), log_time=t)
        js.log({"i": i, "pad": "x" * 50}, log_time=t)
    w.write_metadata("late", {"n": "1"})
    w.close()


@pytest.fixture
def log(tmp_path):
    p = tmp_path / "a.mcap"
    _write(p)
    return p


def test_whole_log_is_read_through_its_index(log):
    with open_log(log, "log") as f:
        assert summary_of(f) is not None and f.tell() == 0
        tail = Tail()
        dec = Decoders()
        got = [(ch.topic, dec.decode(sc, ch, m.data)) for sc, ch, m in messages(f, tail=tail)]
    assert tail.indexed and tail.error is None and len(got) == 2 * N
    fixes = [d for t, d in got if t == "/gnss/fix"]
    cmds = [d for t, d in got if t == "/drive/command"]
    assert fixes[7].latitude == pytest.approx(40.000007) and [c["i"] for c in cmds] == list(range(N))


def test_accept_and_topics_filter(log):
    with open_log(log, "log") as f:
        only = list(messages(f, accept=lambda sc, ch: sc.name == "foxglove.LocationFix"))
        assert {ch.topic for _, ch, _ in only} == {"/gnss/fix"} and len(only) == N
        assert list(messages(f, topics=["/nothing"])) == []


def test_cut_log_is_scanned_to_the_damage(log, tmp_path):
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with open_log(cut, "log") as f:
        assert summary_of(f) is None
        tail = Tail()
        got = list(messages(f, tail=tail))
        assert not tail.indexed and tail.error and 0 < len(got) < 2 * N
        times = [m.log_time for _, ch, m in got if ch.topic == "/drive/command"]
        assert times == sorted(times)
        scan = Scan(f, validate_crcs=True)
        n = sum(1 for _ in scan.records())
        assert n > 0 and scan.error and not scan.footer
        assert {ch.topic for ch in scan.channels.values()} == {"/gnss/fix", "/drive/command"}


def test_decoders_refuse_an_unknown_encoding(log):
    with open_log(log, "log") as f:
        sc, ch, m = next(iter(messages(f, topics=["/drive/command"])))
    assert json.loads(m.data) == Decoders().decode(sc, ch, m.data)

    class Odd:
        id, topic, message_encoding = 99, "/odd", "flatbuffer"

    with pytest.raises(ValueError, match="no decoder for flatbuffer"):
        Decoders().decode(None, Odd(), b"")


@pytest.mark.parametrize("content, expect", [(None, "cannot read: file not found"), (b"hello", "bad magic"),
                                             (b"", "bad magic")])
def test_open_log_refuses(tmp_path, content, expect):
    p = tmp_path / "x.mcap"
    if content is not None:
        p.write_bytes(content)
    with pytest.raises(InputError, match=expect) as exc:
        open_log(p, "where")
    assert exc.value.where == "where"
    with pytest.raises(InputError, match="not a regular file"):
        open_log(tmp_path, "where")


def test_json_compressed_images_are_read_too(tmp_path):
    import base64

    import cv2
    import numpy as np
    from mcap.writer import Writer

    from av4ev_cli.log.images import recording_frames

    img = np.zeros((20, 30, 3), np.uint8)
    img[:, :15] = (0, 200, 0)
    png = cv2.imencode(".png", img)[1].tobytes()
    p = tmp_path / "j.mcap"
    with p.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("foxglove.CompressedImage", "jsonschema", b'{"type":"object"}')
        cid = w.register_channel("/cam", "json", sid)
        other = w.register_channel("/other", "json", w.register_schema("x.Other", "jsonschema", b"{}"))
        for i in range(3):
            w.add_message(other, log_time=i, data=b"not json at all", publish_time=i)
            w.add_message(cid, log_time=i, publish_time=i,
                          data=json.dumps({"format": "png", "data": base64.b64encode(png).decode()}).encode())
        w.finish()
    got = list(recording_frames(p))
    assert len(got) == 3 and (got[0].image == img).all() and got[0].name == "j.mcap#/cam@0"


def test_metadata_whole_and_cut(log, tmp_path):
    with open_log(log, "log") as f:
        tail = Tail()
        assert metadata_of(f, "av4ev", tail) == {"mode": "pursuit"} and tail.indexed and f.tell() == 0
        assert metadata_of(f, "late") == {"n": "1"} and metadata_of(f, "other") is None
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with open_log(cut, "log") as f:
        tail = Tail()
        assert metadata_of(f, "av4ev", tail) == {"mode": "pursuit"}  # found before the damage
        assert not tail.indexed and tail.error is None and f.tell() == 0
        assert metadata_of(f, "late", tail) is None and tail.error  # it was after the cut
        assert len(list(messages(f))) > 0  # the file is still readable from the start
