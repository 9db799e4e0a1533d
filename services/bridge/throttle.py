"""A log line at most once a period per cause, so a fault that persists does not flood the log."""

from __future__ import annotations

import logging
import time


class ThrottledLog:
    """Wraps a logger: `every(key, period, level, msg, *args)` logs unless `key` did lately."""

    def __init__(self, log: logging.Logger):
        self.log = log
        self._last: dict[str, float] = {}

    def every(self, key: str, period: float, level: int, msg: str, *args) -> None:
        now = time.monotonic()
        if now - self._last.get(key, -1e9) >= period:
            self._last[key] = now
            self.log.log(level, msg, *args)

    def forget(self, key: str) -> None:
        """The cause is over: its next occurrence is logged at once."""
        self._last.pop(key, None)
