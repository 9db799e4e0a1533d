"""The gait tick's output (`ragno.gait.engine`): the `Tick`, and what limits the walk.

The joints, leg modes and phases, the support margin now; the clamp reasons in words."""

from __future__ import annotations

import numpy as np

from ragno.gait import guard
from ragno.gait.tick import Tick, leg_modes, mode_name
from ragno.gait.tick_command import moving
from ragno.gait.tick_posture import STEP_LIMIT_TOL


class OutputMixin:
    """Methods of GaitEngine; see the module doc."""

    def _tick(self, t: float, blocked, state_ok: bool, events: list[str], com_l) -> Tick:
        sched = self.sched
        swing = sched.swing.copy()
        phase, event_in = (np.array(v) for v in sched.leg_phases(t))
        self.readings.record(t, sched)
        return Tick(
            t=t,
            q=self.q.copy(),
            modes=leg_modes(sched, t, blocked, swing),
            swing=swing,
            phase=phase,
            event_in=event_in,
            margin=guard.margin(self.feet, ~swing, com_l, self.level.rot_lb),
            transitioning=sched.transitioning,
            clamp_reason="; ".join(r for r in self._clamp_reasons() if r),
            gait=sched.pattern,
            feet=self.feet.copy(),
            twist=self.v_exec.copy(),
            mode=mode_name(self.action, state_ok, sched.stepping, self.recovering),
            events=events,
            strategy=self.strat.describe() if self.strat.level else "",
            standing_up=not sched.stepping and (self.recovering or not self.settled),
        )

    def _clamp_reasons(self) -> list[str]:
        """What limits the walk now: the stride limiter, the strategy, the governor, the
        femur's range."""
        reasons = [self.limit.reason if self.limit is not None else "", self._refused]
        if self.strat.level:
            reasons.append(self.strat.describe())
        if moving(self.v_state):
            reasons.append(self._slow_reason)
        lift_h = min(self.lift_heights())
        if lift_h < self.strat.step_height - STEP_LIMIT_TOL and self.sched.stepping:
            why = (
                f"servo speed in a {self.sched.period:.2f} s {self.sched.pattern.name} cycle"
                if self._servo_limited
                else f"femur range at body height {self.height.h:.3f} m"
            )
            reasons.append(
                f"step height {self.strat.step_height:.3f} m limited to {lift_h:.3f} m ({why})"
            )
        return reasons
