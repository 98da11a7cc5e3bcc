"""The MCS serial protocol: encoding, decoding with resynchronisation, and counters."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from av4ev_cli.errors import InputError
from av4ev_cli.links.mcs_protocol import (
    COMMAND_LEN,
    REPORT_LEN,
    Command,
    CommandDecoder,
    Report,
    ReportDecoder,
    ReportEncoder,
    encode_command,
    encode_report,
    parse_field,
)


def test_command_is_25_bytes_cut_not_rounded():
    assert encode_command(-12.3456, 3.0) == b"steer -12.34 speed 3.0000"
    assert encode_command(0.5, -0.5) == b"steer 0.5000 speed -0.500"
    assert encode_command(55.0, 12.99999) == b"steer 55.000 speed 13.000"  # printed, then cut
    assert all(len(encode_command(s, v)) == COMMAND_LEN for s in (-55, 0, 1e-9, 55) for v in (0, 4.2, 10))


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 1234567.0])
def test_command_refuses_values_that_do_not_fit(bad):
    with pytest.raises(InputError):
        encode_command(bad, 0.0)


def test_report_layout_and_nul_padding():
    r = encode_report(0.12, 3.5, "info")
    assert len(r) == REPORT_LEN
    assert r == b"steer 0.12\x00\x00 speed 3.50\x00\x00 type info"
    with pytest.raises(InputError):
        encode_report(0.0, 0.0, "what")  # type: ignore[arg-type]


def test_stale_characters_after_a_shorter_number_are_ignored():
    enc = ReportEncoder(stale=True)
    first = enc.encode(-0.45, -12.34, "cmmd")
    second = enc.encode(0.1, 1.0, "info")
    assert first[6:12] == b"-0.45\x00" and second[6:12] == b"0.10\x00\x00"
    assert second[19:25] == b"1.00\x004"  # the 4 of -12.34 is stale
    dec = ReportDecoder()
    assert dec.feed(first + second) == [Report(-0.45, -12.34, "cmmd"), Report(0.1, 1.0, "info")]
    assert dec.stats.corrupt == 0 and dec.stats.skipped_bytes == 0


def test_parse_field_forms():
    assert parse_field(b"0.12\x004") == 0.12
    assert parse_field(b"0Z12\x00\x00") is None  # a letter inside a number is corruption, not 0
    assert parse_field(b"\x00\x00\x00\x00\x00\x00") is None
    assert parse_field(b"  1.5\x00") == 1.5
    assert parse_field(b"-x.1\x00\x00") is None


def test_byte_by_byte_and_any_split():
    frames = [encode_command(s, v) for s, v in ((10.0, 1.0), (-20.5, 2.25), (0.0, 0.0))]
    stream = b"".join(frames)
    for split in (1, 3, 7, 24, 25, 26, 1000):
        dec = CommandDecoder()
        got = []
        for i in range(0, len(stream), split):
            got += dec.feed(stream[i : i + split])
        assert got == [Command(10.0, 1.0), Command(-20.5, 2.25), Command(0.0, 0.0)]
        assert dec.stats.frames == 3 and dec.stats.corrupt == 0


def test_resynchronises_after_garbage_and_a_truncated_frame():
    good = encode_report(0.2, 2.0, "info")
    truncated = good[:20]  # bytes lost on the wire
    corrupt = good[:8] + b"#" + good[9:]  # a letter where a digit was
    dec = ReportDecoder()
    out = dec.feed(b"\xff\x00garbage" + good + truncated + good + corrupt + good + b"ste")
    assert out == [Report(0.2, 2.0, "info")] * 3
    assert dec.stats.frames == 3
    assert dec.stats.corrupt == 2
    assert dec.stats.skipped_bytes >= 9 + 20
    assert dec.feed(b"er ") == []  # the kept tail "ste" + "er " starts a frame
    assert dec.feed(good[6:]) == [Report(0.2, 2.0, "info")]


def test_implausible_values_are_rejected():
    dec = CommandDecoder()
    assert dec.feed(b"steer 999.00 speed 1.0000") == []
    assert dec.stats.corrupt == 1
    dec2 = ReportDecoder()
    assert dec2.feed(b"steer 0.10\x00\x00 speed 1.00\x00\x00 type xxxx") == []
    assert dec2.stats.corrupt == 1


def test_one_in_five_corrupted_frames_are_counted_and_the_rest_decoded():
    rng = random.Random(5)
    enc = ReportEncoder()
    sent, stream = [], bytearray()
    for i in range(500):
        steer, speed = round(rng.uniform(-0.9, 0.9), 2), round(rng.uniform(0, 9.9), 2)
        kind = "info" if i % 3 else "cmmd"
        frame = bytearray(enc.encode(steer, speed, kind))
        if i % 5 == 4:  # every fifth frame loses its marker or a value character becomes a letter
            pos = rng.choice([0, 2, 7, 20, 32])
            frame[pos] = ord("Z")
        else:
            sent.append(Report(steer, speed, kind))
        stream += frame
    dec = ReportDecoder()
    got = dec.feed(bytes(stream))
    assert got == sent
    assert dec.stats.frames == 400
    assert dec.stats.corrupt + (dec.stats.skipped_bytes > 0) >= 1
    assert dec.stats.by_kind["info"] + dec.stats.by_kind["cmmd"] == 400


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=80), max_size=20))
def test_fuzz_never_raises_and_counts_every_byte(chunks):
    for dec in (CommandDecoder(), ReportDecoder()):
        n = 0
        for c in chunks:
            n += len(dec.feed(c))
        assert n == dec.stats.frames
        assert dec.stats.skipped_bytes <= sum(map(len, chunks))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-55, 55), st.floats(0, 20)), min_size=1, max_size=10),
       st.binary(max_size=40))
def test_fuzz_frames_survive_garbage_between_them(values, junk):
    junk = junk.replace(b"s", b"?")  # junk without an "s" cannot start a false frame
    stream = b"".join(junk + encode_command(s, v) for s, v in values)
    got = CommandDecoder().feed(stream)
    assert [(c.steer_deg, c.speed_mps) for c in got] == [
        (float(f"{s:.4f}"[:6]), float(f"{v:.4f}"[:6])) for s, v in values]
