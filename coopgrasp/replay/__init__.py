"""Replay of logs in Rerun."""
