"""Frame sources: live python-can buses, replayed logs, the built-in demo robot."""
