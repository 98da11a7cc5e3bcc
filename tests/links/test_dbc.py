"""The shipped av4ev.dbc matches the firmware's table and round-trips through cantools."""

from __future__ import annotations

import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.links.dbc import SHIPPED_DBC, load_dbc


@pytest.fixture(scope="module")
def spec():
    return load_dbc()


def test_messages_ids_senders_rates(spec):
    table = {0x100: ("MCS", 20.0), 0x101: ("TBWS", 5.0), 0x102: ("EBS", 5.0), 0x103: ("SBWS_RW", 5.0),
             0x104: ("SBWS_HW", 5.0)}
    assert set(spec.by_id) == set(table)
    for fid, (sender, hz) in table.items():
        m = spec.by_id[fid]
        assert (m.sender, m.expected_hz, m.dlc) == (sender, hz, 4)
    assert spec.bitrate == 50000
    assert set(spec.senders()) == {"MCS", "TBWS", "EBS", "SBWS_RW", "SBWS_HW"}
    assert set(spec.by_id[0x100].message.signals[0].receivers) == {"TBWS", "EBS", "SBWS_RW", "SBWS_HW"}
    assert all(s.receivers == ["MCS"] for fid in (0x101, 0x102, 0x103, 0x104) for s in spec.by_id[fid].message.signals)


def test_command_bytes_are_the_firmware_layout(spec):
    # steer -20 deg -> 35, brake 30 psi, throttle 45 %, forward
    data = spec.encode("MCS_Command", {"SteerCmd": -20, "BrakeCmd": 30, "ThrottleCmd": 45, "Direction": 1})
    assert data == bytes([35, 30, 45, 1])
    assert spec.decode(0x100, data) == {"SteerCmd": -20, "BrakeCmd": 30, "ThrottleCmd": 45, "Direction": 1}
    assert spec.decode(0x100, bytes([0, 150, 100, 0]))["SteerCmd"] == -55
    assert spec.decode(0x100, bytes([110, 0, 0, 1]))["SteerCmd"] == 55


def test_feedback_scaling(spec):
    assert spec.decode(0x101, bytes([42, 0, 0, 0])) == {"Speed": pytest.approx(4.2)}
    assert spec.decode(0x102, bytes([120, 0, 0, 0])) == {"BrakePressure": 120}
    assert spec.decode(0x103, bytes([65, 0, 0, 0])) == {"SteerShaftAngle": 10}
    assert spec.decode(0x104, bytes([65, 0, 0, 0])) == {"HandWheelAngle": -10}  # byte = -deg + 55
    assert spec.encode(0x104, {"HandWheelAngle": 20}) == bytes([35, 0, 0, 0])
    assert spec.encode(0x101, {"Speed": 2.5}) == bytes([25, 0, 0, 0])
    assert spec.by_id[0x101].units == {"Speed": "m/s"}
    assert spec.by_id[0x100].units["BrakeCmd"] == "psi"


@pytest.mark.parametrize("fid", [0x100, 0x101, 0x102, 0x103, 0x104])
def test_round_trip_every_raw_byte(spec, fid):
    msg = spec.by_id[fid].message
    for raw in range(0, 111):
        data = bytes([raw, 0, 0, 0]) if fid != 0x100 else bytes([raw, 0, 0, 1])
        values = spec.decode(fid, data)
        try:
            again = spec.encode(fid, values)
        except InputError:
            # outside the DBC range (e.g. a speed byte above 25.5 m/s cannot happen at 0..110)
            pytest.fail(f"{msg.name} {raw} decoded to {values} but did not encode back")
        assert again == data, (msg.name, raw)


def test_wrong_length_and_unknown_ids_are_not_decoded(spec):
    assert spec.decode(0x101, b"") is None
    assert spec.decode(0x101, bytes(8)) is None
    assert spec.decode(0x7FF, bytes(4)) is None
    with pytest.raises(InputError):
        spec.encode("NoSuch", {})
    with pytest.raises(InputError):
        spec.encode("MCS_Command", {"SteerCmd": 90, "BrakeCmd": 0, "ThrottleCmd": 0, "Direction": 1})


def test_other_dbc_files(tmp_path):
    other = tmp_path / "other.dbc"
    other.write_text(SHIPPED_DBC.read_text().replace("BO_ 257 TBWS_Feedback", "BO_ 273 TBWS_Feedback")
                     .replace("BO_ 257 200", "BO_ 273 100").replace("CM_ SG_ 257", "CM_ SG_ 273"))
    spec = load_dbc(other)
    assert spec.by_id[0x111].expected_hz == 10.0
    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ nonsense\n")
    with pytest.raises(InputError, match="not a valid DBC"):
        load_dbc(bad, "--dbc")
    with pytest.raises(InputError, match="file not found"):
        load_dbc(tmp_path / "missing.dbc", "--dbc")
    with pytest.raises(InputError, match="is not a file"):
        load_dbc(tmp_path, "--dbc")


LIES = {  # a DBC that lies (issue 22, item 16): what it says, and the one line that refuses it
    "a negative cycle time": (('BA_ "GenMsgCycleTime" BO_ 257 200;', 'BA_ "GenMsgCycleTime" BO_ 257 -50;'),
                              "message TBWS_Feedback (0x101) has GenMsgCycleTime -50 ms; expected 0 (not cyclic) "
                              "to 65535 ms"),
    "a cycle time of days": (('BA_ "GenMsgCycleTime" BO_ 258 200;', 'BA_ "GenMsgCycleTime" BO_ 258 99999999;'),
                             "message EBS_Feedback (0x102) has GenMsgCycleTime 99999999 ms"),
    "two messages on one ID": (("BO_ 258 EBS_Feedback", "BO_ 257 EBS_Feedback"),
                               "two messages on ID 0x101: TBWS_Feedback and EBS_Feedback; an ID has one message"),
    "a 200-byte frame": (("BO_ 257 TBWS_Feedback: 4", "BO_ 257 TBWS_Feedback: 200"),
                         "message TBWS_Feedback (0x101) is 200 bytes long; a classic CAN frame carries 0 to 8"),
}


@pytest.mark.parametrize("lie", sorted(LIES))
def test_a_dbc_that_lies_is_refused_in_one_line(tmp_path, capsys, lie):
    (old, new), says = LIES[lie]
    text = SHIPPED_DBC.read_text()
    assert old in text
    p = tmp_path / "lies.dbc"
    p.write_text(text.replace(old, new))
    with pytest.raises(InputError) as err:
        load_dbc(p, "--dbc")
    assert str(err.value).startswith(f"--dbc {p}: {says}")
    assert capsys.readouterr().err == ""  # cantools' "Overwriting message ..." never reaches the terminal
