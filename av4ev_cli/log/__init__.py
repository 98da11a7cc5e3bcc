"""Logs: the MCAP writer and reader, camera frames in them, and log summaries."""
