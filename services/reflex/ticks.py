"""Lockstep: the reflex's inputs put back in tick order, so its events depend on sim time alone.

In lockstep each tick brings four messages stamped with the tick's sim time: the sim's
state/joints and state/contacts, then the gait's cmd/joints and gait/phase (its answer).
They arrive on several Zenoh threads in a load-dependent order; judged as they come, a
reading could meet its phase a tick early or late. `TickOrder` keeps them by stamp and
hands out whole ticks, oldest first, in the order the robot produced them (readings, then
the answer). A tick is ready when each of its four messages is in or lost: one key's
messages arrive in the order they were put, so a later message of a key the tick lacks
means the tick's was lost on the way (state keys are best effort); it goes out with what
it has. A message repeated (the sim resends a tick the gait has not answered)
or older than the last tick handed out is dropped; a stamp far behind it is a restarted
robot clock: everything held is forgotten.
"""

from __future__ import annotations

import threading

KINDS = ("joints", "contacts", "command", "phase")  # the order a tick is fed in
RESTART_S = 1.0  # a stamp this far behind the last tick handed out: a new time base
MAX_HELD = 200  # ticks held at most (a missing kind for ever: the oldest go out)


def _key(t: float) -> int:
    """A stamp as an integer number of microseconds (stamps pass through nanoseconds)."""
    return round(t * 1e6)


class TickOrder:
    """Messages by tick; `put` returns the ticks that became ready, each as
    (t, {kind: payload}), oldest first. Thread-safe."""

    def __init__(self):
        self.lock = threading.Lock()
        self.held: dict[int, tuple[float, dict]] = {}
        self.latest = dict.fromkeys(KINDS, -1)  # key of the newest message of each kind
        self.done = None  # key of the last tick handed out
        self.incomplete = 0  # ticks handed out without all four messages
        self.dropped = 0  # repeats and messages older than the last tick handed out

    def put(self, kind: str, t: float, payload) -> list[tuple[float, dict]]:
        if kind not in KINDS:
            raise ValueError(f"unknown input kind {kind!r}; known: {', '.join(KINDS)}")
        k = _key(t)
        with self.lock:
            if self.done is not None and k <= self.done:
                if k < self.done - _key(RESTART_S):
                    self.held.clear()
                    self.done = None
                    self.latest = dict.fromkeys(KINDS, -1)
                else:
                    self.dropped += 1
                    return []
            tick = self.held.setdefault(k, (t, {}))[1]
            if kind in tick:
                self.dropped += 1
                return []
            tick[kind] = payload
            self.latest[kind] = max(self.latest[kind], k)
            return self._ready()

    def _ready(self) -> list[tuple[float, dict]]:
        out = []
        for k in sorted(self.held):
            t, msgs = self.held[k]
            ready = all(kind in msgs or self.latest[kind] > k for kind in KINDS)
            if not ready and len(self.held) <= MAX_HELD:
                break
            del self.held[k]
            self.incomplete += len(msgs) < len(KINDS)
            out.append((t, msgs))
            self.done = k
        return out
