"""The rate of rejected messages, which degrades a node's health while it is high.

A node rejects malformed, oversized or out-of-range messages one by one and counts them
per key (Health.rejected); a few are a stray sender, thousands a second are a flood or a
broken peer that the health must show, not "OK".
"""

from __future__ import annotations

DEGRADED_PER_S = 50.0  # rejections a second (over one health period) that degrade health


class RejectRate:
    """`update(rejected, now)` once a health period: why the health is degraded, or ''."""

    def __init__(self, limit_per_s: float = DEGRADED_PER_S):
        self.limit_per_s = limit_per_s
        self._last: dict[str, int] = {}
        self._t: float | None = None

    def update(self, rejected: dict[str, int], now: float) -> str:
        """The keys rejecting faster than the limit since the last call, in words."""
        last, t_last = self._last, self._t
        self._last, self._t = dict(rejected), now
        if t_last is None or now <= t_last:
            return ""
        dt = now - t_last
        rates = {k: (n - last.get(k, 0)) / dt for k, n in rejected.items()}
        fast = sorted((r, k) for k, r in rates.items() if r > self.limit_per_s)
        if not fast:
            return ""
        return "rejecting " + ", ".join(f"{r:.0f} messages/s on {k}" for r, k in fast[::-1])
