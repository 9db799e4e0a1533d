"""Which plan a foot-switch reading stands for: the command the robot was executing when read.

In real time the robot runs behind the gait (its state -> command -> next tick pipeline
and the gait's own tick): judged against the gait's present plan every liftoff would
look like an early contact and every touchdown like a missed one. So each tick's plan
is kept, and a reading is judged against the plan of `Sensors.plan_t` (the stamp of the
command in effect when it was read), at the time it stands for: one control period on,
never before the previous reading's time. In lockstep (`plan_t` None) that is the
present plan.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ragno.gait.floats import clip
from ragno.gait.patterns import N_LEGS
from ragno.gait.scheduler import LegScheduler

PLAN_HISTORY = 100  # ticks of swing plans kept to judge late foot-switch readings
TIME_TOL = 1e-6  # s: a plan and a reading this close in time are of the same instant
NEW_READING = 1e-9  # s: a reading standing for a time this much later is a new one
MAX_READ_DT = 0.2  # s: a longer gap between readings counts as this


class SwitchReadings:
    """The plans sent, and the plan the latest switch reading stands for (`view`)."""

    def __init__(self):
        self.plans: deque = deque(maxlen=PLAN_HISTORY)  # (t, swing, t_lift, t_td) sent
        # (t the switches stand for, swing, t_lift, t_td of the plan then, new reading)
        self.view: tuple | None = None
        self.await_ground = np.full(N_LEGS, math.nan)  # planned touchdown, no reading yet

    def record(self, t: float, sched: LegScheduler) -> None:
        """The plan of the command sent at t."""
        self.plans.append((t, sched.swing.copy(), sched.t_lift.copy(), sched.t_td.copy()))

    def read(self, t: float, dt: float, plan_t: float | None, contacts, sched, rate_hz) -> float:
        """Take this tick's switches: the plan they stand for becomes `view`. Returns the
        reading time step: a foot feeling for the ground goes down with the readings that
        found none, so a late reading does not send it deeper than in lockstep."""
        prev, self.view = self.view, self._view(t, plan_t, contacts, sched, rate_hz)
        if prev is None or self.view is None:
            return dt
        return min(max(self.view[0] - prev[0], 0.0), MAX_READ_DT)

    def _view(self, t: float, plan_t: float | None, contacts, sched, rate_hz) -> tuple | None:
        """(t the switches stand for, swing, t_lift, t_td of the plan the robot executed
        then, new reading). None: no switches, or a reading older than the plans kept."""
        if contacts is None:
            return None
        if plan_t is None:
            return (t, sched.swing.copy(), sched.t_lift.copy(), sched.t_td.copy(), True)
        entry = None
        for e in reversed(self.plans):
            if e[0] <= plan_t + TIME_TOL:
                entry = e
                break
        if entry is None:
            return None
        tv = min(t, plan_t + 1.0 / rate_hz)
        last = self.view[0] if self.view is not None else -math.inf
        return (max(tv, last), *entry[1:], tv > last + NEW_READING)

    def time(self, t: float) -> float:
        """The time the switches stand for (t without a reading)."""
        return self.view[0] if self.view is not None else t

    def behind(self, t: float) -> bool:
        """The switches stand for an earlier time than t: they lag the plan."""
        return self.view is not None and self.view[0] < t - TIME_TOL

    def new_swing_progress(self) -> tuple | None:
        """For a new reading: (t it stands for, swing, progress u of each swing, s to each
        touchdown) in the plan it stands for; None if there is no new reading."""
        view = self.view
        if view is None or not view[4]:
            return None
        tv, swing, t_lift, t_td, _ = view
        # np.where(span > 0, np.clip((tv - t_lift) / span, 0, 1), 1), t_td - tv, in floats
        u, to_td = [], []
        for lift, td in zip(t_lift.tolist(), t_td.tolist(), strict=True):
            span = td - lift
            u.append(clip((tv - lift) / span, 0.0, 1.0) if span > 0 else 1.0)
            to_td.append(td - tv)
        return tv, swing, u, to_td

    def await_reading(self, i: int, t: float) -> None:
        """Leg i was put down at t before any reading covered its touchdown."""
        self.await_ground[i] = t

    def no_ground_found(self, swing: np.ndarray, contacts) -> list[int]:
        """Legs put down before the switches were read at their touchdown whose reading
        has come: those with an open switch (they start feeling for the ground)."""
        view, out = self.view, []
        for i in np.flatnonzero(~np.isnan(self.await_ground)):
            if swing[i] or contacts is None or view is None:
                self.await_ground[i] = math.nan
            elif view[0] >= self.await_ground[i] - TIME_TOL:
                self.await_ground[i] = math.nan
                if not contacts[i]:
                    out.append(int(i))
        return out
