"""Bring-up of a new robot: `ragno doctor` (checks) and `ragno calibrate` (servo offsets)."""
