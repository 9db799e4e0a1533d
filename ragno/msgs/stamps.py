"""Message times: a header's stamp in seconds, and the time of any message the stack carries."""

from __future__ import annotations

from google.protobuf.message import Message


def stamp_s(msg: Message) -> float:
    """`header.stamp` in seconds (every ragno.* message has a header; unset reads 0)."""
    return msg.header.stamp.ToNanoseconds() * 1e-9


def time_ns(msg: Message) -> int | None:
    """The stack time of a message: header.stamp, or `timestamp` (foxglove types); None."""
    fields = msg.DESCRIPTOR.fields_by_name
    if "header" in fields and msg.HasField("header") and msg.header.HasField("stamp"):
        return msg.header.stamp.ToNanoseconds()
    if "timestamp" in fields and msg.HasField("timestamp"):
        return msg.timestamp.ToNanoseconds()
    return None


def time_s(msg: Message) -> float | None:
    """`time_ns` in seconds."""
    ns = time_ns(msg)
    return None if ns is None else ns * 1e-9


# A robot's clock only runs forward; a stamp this far behind the latest one seen is a
# new time base (a sim restarted, another robot source, a replay started again), not
# a late message (those are a few control periods behind at most).
RESTART_BACK_S = 1.0


class TimeBase:
    """Notices a robot time base that restarts: `restarted(t)` is True for the first stamp
    of a new one. Whoever keeps time (a last tick, a table keyed by stamp) drops it then."""

    def __init__(self, back_s: float = RESTART_BACK_S):
        self.back_s = back_s
        self.latest: float | None = None
        self.restarts = 0

    def restarted(self, t: float) -> bool:
        """Take stamp t (s); True when it starts a new time base."""
        new = self.latest is not None and t < self.latest - self.back_s
        if new:
            self.restarts += 1
        if self.latest is None or new or t > self.latest:
            self.latest = t
        return new
