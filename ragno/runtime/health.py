"""A node's health message: its state, the stats it reports, degraded while it rejects fast."""

from __future__ import annotations

import time
from collections.abc import Callable

from ragno.msgs import Health


class HealthReport:
    """The Node's health and stats (a part of Node: its `_stats`, `_state`, `_detail`,
    `rejected`, `_reject_rate`, `_health_pub`, `options` and `stop_event` are the Node's)."""

    def add_stat(self, name: str, fn: Callable[[], float]) -> None:
        """A figure reported in every health message (a rate, a counter, a latency)."""
        self._stats[name] = fn

    def set_health(self, state: int, detail: str = "") -> None:
        self._degraded_by_rejects = False  # the service's own word stands
        if (state, detail) != (self._state, self._detail):
            self._state, self._detail = state, detail
            self._publish_health()

    def _follow_rejects(self) -> None:
        """Degrade an OK health while messages are rejected fast; OK again once they stop."""
        why = self._reject_rate.update(self.rejected, time.monotonic())
        if why and (self._state == Health.STATE_OK or self._degraded_by_rejects):
            self._state, self._detail = Health.STATE_DEGRADED, why
            self._degraded_by_rejects = True
        elif not why and self._degraded_by_rejects:
            self._degraded_by_rejects = False
            if self._state == Health.STATE_DEGRADED:
                self._state, self._detail = Health.STATE_OK, ""

    def _publish_health(self) -> None:
        h = Health(
            service=self.service,
            state=self._state,
            detail=self._detail,
            uptime=time.monotonic() - self._started,
        )
        for name, fn in self._stats.items():
            try:
                v = float(fn())
                if v == v and abs(v) != float("inf"):
                    h.stats[name] = v
            except Exception:  # noqa: BLE001
                pass
        for k, n in self.rejected.items():
            h.rejected[k] = n
        self._health_pub.put(h, stamp=time.time())

    def _health_loop(self) -> None:
        if self._state == Health.STATE_STARTING:
            self._state = Health.STATE_OK
        while not self.stop_event.wait(self.options.health_period):
            try:
                self._follow_rejects()
                self._publish_health()
            except Exception:  # noqa: BLE001 - the session may be closing
                return
