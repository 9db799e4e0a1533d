"""`--clock sim`: measurements stamped on the simulator's clock (the hil profile), not the wall.

With simulated hardware the stack's clock is `sim/clock` (docs/design.md §6). A measurement
that arrives after the clock of tick k was read during the period that ends at tick k+1:
it is stamped with that end, ``sim_time(k) + period``, so the gait's lockstep tick k+1
finds the state of its period (the firmware is paused while the gait answers; no reading
of the tick's own instant can arrive). Before the first clock: sim time 0.
"""

from __future__ import annotations

import threading

from ragno.msgs import keys

DEFAULT_PERIOD_S = 0.02  # the control tick, until two clocks have shown the real one


class SimClock:
    """The latest sim/clock, as a stamp for what arrives now."""

    def __init__(self):
        self._lock = threading.Lock()
        self._t: float | None = None
        self._tick = 0
        self.period = DEFAULT_PERIOD_S

    def on_clock(self, msg) -> None:
        with self._lock:
            if self._t is not None and msg.tick > self._tick and msg.sim_time > self._t:
                self.period = (msg.sim_time - self._t) / (msg.tick - self._tick)
            if self._t is None or msg.tick != self._tick or msg.sim_time < self._t:
                self._t, self._tick = msg.sim_time, msg.tick

    def now(self) -> float:
        with self._lock:
            return 0.0 if self._t is None else self._t + self.period


def follow_sim_clock(node) -> SimClock:
    """The node's stamps (`node.now()`) on the simulator's clock from now on."""
    clock = SimClock()
    node.subscribe(keys.SIM_CLOCK, clock.on_clock)
    node.set_clock(clock.now)
    return clock
