"""``av4ev log info FILE``: summarise an MCAP log or a rosbag2 recording (channels, counts, duration, recovered or
not); ``av4ev log export RUN.mcap --ros2``: a drive log as a ROS 2 bag."""

from __future__ import annotations

from pathlib import Path

import typer

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import FORCE, JSON, check_output
from av4ev_cli.errors import InputError

app = typer.Typer(help="Look into drive logs and ROS 2 recordings; export a log as a ROS 2 bag.",
                  no_args_is_help=True)


@app.command("info")
def info(file: Path = typer.Argument(..., help="MCAP log file, or a rosbag2 recording (folder or .db3)."),
         json_out: bool = JSON) -> None:
    """Channels (topics), types, message counts, duration, metadata and attachments of a log; reads cut-short files.

    Examples:
      av4ev log info runs/20250601-140000-pursuit.mcap
      av4ev log info rosbag2_2024_05_04-13_12_01/
    """
    from rich.table import Table

    from av4ev_cli.log.info import log_info

    env = get_env()
    s = log_info(file)
    if json_out:
        env.print_json(s)
        return
    if s["complete"]:
        state = "closed cleanly" if s["format"] == "MCAP" else s["format"]
    else:
        state = f"cut short, recovered to the last complete chunk ({s['error']})"
    table = Table(title=f"{file}: {s['messages']} messages over {s['duration_s']:.1f} s, {state}")
    for col in ("topic", "schema", "encoding", "messages"):
        table.add_column(col)
    for ch in s["channels"]:
        table.add_row(ch["topic"], ch["schema"], ch["message_encoding"], str(ch["messages"]))
    env.console.print(table)
    for name, meta in s["metadata"].items():
        env.info(f"metadata {name}: " + ", ".join(f"{k}={v}" for k, v in meta.items() if k != "config_json"))
    for a in s["attachments"]:
        env.info(f"attachment {a['name']} ({a['media_type']}, {a['bytes']} bytes)")


@app.command("export")
def export(
    file: Path = typer.Argument(..., help="MCAP log written by av4ev drive."),
    ros2: bool = typer.Option(False, "--ros2", help="Write a ROS 2 bag (rosbag2 MCAP: ros2msg schemas, CDR) that "
                              "ros2 bag play accepts (the only format so far: required)."),
    output: Path = typer.Option(None, "-o", "--output", dir_okay=False,
                                help="The bag to write (default: RUN_ros2.mcap beside the log)."),
    force: bool = FORCE,
    json_out: bool = JSON,
) -> None:
    """Convert a drive log into a ROS 2 bag: NavSatFix, Odometry (the EKF pose), TF, LaserScan, CompressedImage,
    AckermannDriveStamped (commands and MCS feedback on the original stack's topics), DiagnosticArray (watchdog).

    Example:
      av4ev log export runs/20250601-140000-pursuit.mcap --ros2 -o runs/pursuit_ros2.mcap
    """
    from av4ev_cli.log.ros2_export import export_ros2

    env = get_env()
    if not ros2:
        raise InputError("choose the format to export to: --ros2 (a ROS 2 bag)", "log export")
    out = output if output is not None else file.with_name(f"{file.stem}_ros2.mcap")
    check_output(out, "-o", inputs=[file], force=force)
    s = export_ros2(file, out)
    if json_out:
        env.print_json(s)
        return
    env.info(f"wrote {out}: " + ", ".join(f"{t} {n}" for t, n in s["written"].items()))
    if s["left_out"]:
        env.info("left out (no standard ROS 2 type): " + ", ".join(s["left_out"]))
    if s["damage"]:
        env.warn(f"the log was cut short: exported up to the damage ({s['damage']})")
