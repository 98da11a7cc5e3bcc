"""Logs: the one MCAP writer and reader (mcap_log.py); image channels live beside it."""
