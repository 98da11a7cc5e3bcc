"""``av4ev log info FILE``: summarise an MCAP log (channels, counts, duration, recovered or not)."""

from __future__ import annotations

from pathlib import Path

import typer

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON

app = typer.Typer(help="Look into MCAP logs written by av4ev drive and ROS 2 recordings; export a log as a ROS 2 bag.",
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
    state = s["format"] if s["format"] != "MCAP" else "closed cleanly" if s["complete"] else f"cut short, recovered to the last complete chunk ({s['error']})"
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
