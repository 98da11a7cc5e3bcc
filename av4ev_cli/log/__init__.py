"""Logs: the one MCAP writer and reader (mcap_log.py), camera frames in them (images.py)."""
