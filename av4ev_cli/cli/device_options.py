"""The kart's device options (and the run's files), shared by ``preflight`` and ``drive --backend kart``: one name,
one help text.

``note`` says where the option applies in that command (``drive``: ``--backend kart``); the same
device goes to the same option everywhere, so preflight's command line is the drive's.
"""

from __future__ import annotations

from typing import Any

import typer


def _with(note: str, text: str) -> str:
    return f"{text} ({note})." if note else f"{text}."


def mcs_port(note: str = "") -> Any:
    return typer.Option(None, "--mcs-port", metavar="DEVICE", help=_with(
        note, "MCS serial port (the USB-TTL adapter), e.g. /dev/ttyUSB0 or av4ev emulate's pty"))


def gnss_port(note: str = "") -> Any:
    return typer.Option(None, "--gnss-port", metavar="DEVICE", help=_with(
        note, "GNSS receiver's NMEA serial port; its HDT or Septentrio PSSN,HRP sentences give the dual-antenna "
              "heading"))


GNSS_BAUD = typer.Option(115200, "--gnss-baud", metavar="BAUD", help="Baud rate of --gnss-port.")


def gpsd(note: str = "") -> Any:
    return typer.Option(None, "--gpsd", metavar="HOST:PORT", help=_with(
        note, "GNSS fixes (and ATT headings) from gpsd instead of --gnss-port"))


def imu_port(note: str = "") -> Any:
    return typer.Option(None, "--imu-port", metavar="DEVICE", help=_with(
        note, "BNO055 IMU UART: heading and yaw rate, aligned from the dual-antenna heading or the GNSS course"))


def camera(note: str = "") -> Any:
    return typer.Option(None, "--camera", metavar="INDEX|URL|FILE", help=_with(
        note, "Camera: a device index, a stream URL or a video file"))


def kill_switch_tested(note: str) -> Any:
    return typer.Option(False, "--kill-switch-tested", help=f"The operator tested the remote kill switch today "
                                                            f"({note}).")


VEHICLE = typer.Option("av4ev-gokart", "--vehicle", help="Vehicle file name or path.")


# The run's files, shared by drive and preflight the same way: one option each, the note says what it is for.
def track(note: str = "") -> Any:
    return typer.Option("purdue-gp", "--track", help=_with(note, "Track name or YAML file"))


def raceline(help_text: str) -> Any:
    return typer.Option(None, "--raceline", metavar="CSV", dir_okay=False, help=help_text)


def calibration(note: str = "") -> Any:
    return typer.Option("oakd-bev", "--calibration", help=_with(note, "BEV calibration name or path"))


def drive_config(help_text: str) -> Any:
    return typer.Option(None, "--config", dir_okay=False, help=help_text)
