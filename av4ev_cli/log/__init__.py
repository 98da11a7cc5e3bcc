"""Logs: the one MCAP reader (mcap_read.py: open, summary, scan to a torn tail, decoders), the JSON
logger and reader (mcap_log.py), the drive's Foxglove SDK log (run_log.py), ``log info`` (info.py),
camera frames in logs and image files (images.py)."""
