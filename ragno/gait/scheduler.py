"""Phase scheduling: when each leg lifts and lands, and online switches between patterns.

One global phase Phi grows by dt / period while the robot steps. Under a pattern with
shift s, leg i should land at Phi = offset[i] + s (mod 1) and lift `1 - duty` earlier.
Each leg keeps its own plan (`next_lift`, `planned_td`, in Phi) and its swing times in
seconds, so:

* a switch (new pattern, duty or period) only re-plans legs that are on the ground,
  and only their *next* liftoff; a leg in the air finishes the swing it started. The
  new pattern's shift is the one that disturbs the legs' present stance timing least
  (`best_shift`), so a switch never needs the robot to stop.
* a leg that is late (its liftoff was held back by the engine's stability guard) lifts
  as soon as it may and shortens its swing, down to `min_swing` of the nominal one, to
  land on the new pattern's beat; the legs fall into step within a cycle or two.

The scheduler knows nothing of geometry: the engine decides which due legs may lift.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait.patterns import N_LEGS, GaitPattern

EPS = 1e-9


class LegScheduler:
    """Per-leg liftoff/touchdown timing under a (switchable) gait pattern."""

    def __init__(
        self,
        pattern: GaitPattern,
        duty: float,
        period: float,
        min_swing: float = 0.8,
        min_stance: float = 0.3,
    ):
        self.pattern, self.duty, self.period = pattern, duty, period
        self.min_swing = min_swing  # shortest swing, fraction of the nominal
        self.min_stance = min_stance  # shortest stance, fraction of the nominal
        self.phi = 0.0
        self.shift = 0.0
        self.stepping = False
        self.swing = np.zeros(N_LEGS, dtype=bool)
        self.t_lift = np.zeros(N_LEGS)
        self.t_td = np.zeros(N_LEGS)  # planned touchdown time of a swing, s
        self.t_down = np.full(N_LEGS, -math.inf)  # last touchdown, s
        self.next_lift = np.full(N_LEGS, math.inf)  # Phi
        self.planned_td = np.full(N_LEGS, math.inf)  # Phi of the beat the next swing ends on
        self.beat_td = np.full(N_LEGS, -math.inf)  # Phi of the beat the present swing ends on
        self.swings_since_switch = np.zeros(N_LEGS, dtype=int)
        self.switched_at = -math.inf

    # -- helpers ---------------------------------------------------------------------
    @property
    def stance_time(self) -> float:
        return self.duty * self.period

    @property
    def swing_time(self) -> float:
        return (1.0 - self.duty) * self.period

    def _plan(
        self, i: int, earliest: float, pattern: GaitPattern, duty: float, shift: float
    ) -> tuple[float, float]:
        """(liftoff Phi, touchdown Phi) of leg i's next swing, not before `earliest`.

        A beat may be joined late by up to (1 - min_swing) of a swing: the swing is then
        shortened to land on time.
        """
        base = pattern.offsets[i] + shift - (1.0 - duty)
        late = (1.0 - self.min_swing) * (1.0 - duty)
        k = math.ceil(earliest - late - base - EPS)
        lift = base + k
        return max(lift, earliest), lift + (1.0 - duty)

    def _earliest(self, i: int, t: float, period: float, duty: float) -> float:
        stood = t - self.t_down[i]
        need = self.min_stance * duty * period - stood
        return self.phi + max(0.0, need) / period

    def _replan(self, t: float) -> None:
        for i in range(N_LEGS):
            if not self.swing[i]:
                self.next_lift[i], self.planned_td[i] = self._plan(
                    i,
                    self._earliest(i, t, self.period, self.duty),
                    self.pattern,
                    self.duty,
                    self.shift,
                )

    # -- starting, stopping, switching -------------------------------------------------
    def start(self, t: float) -> None:
        """Begin stepping: the pattern's first beat lifts now."""
        if self.stepping:
            return
        self.stepping = True
        first = _first_leg(self.pattern, self.duty)
        self.shift = self.phi - (self.pattern.offsets[first] - (1.0 - self.duty))
        self.t_down[:] = np.where(self.swing, self.t_down, -math.inf)
        self._replan(t)

    def halt(self) -> None:
        """Stop stepping (all feet are down): the phase freezes."""
        self.stepping = False
        self.next_lift[:] = math.inf

    def set_pattern(
        self, pattern: GaitPattern, duty: float, period: float, t: float, budget=None
    ) -> bool:
        """Switch pattern, duty or period online; True if the leg sequence changed.

        budget (6,): s each stance foot can still walk before it leaves its workspace.
        """
        changed = pattern is not self.pattern
        if changed and self.stepping:
            self.shift = self.best_shift(pattern, duty, period, t, budget)
            self.swings_since_switch[:] = 0
            self.switched_at = t
        self.pattern, self.duty, self.period = pattern, duty, period
        if self.stepping:
            self._replan(t)
        return changed

    def best_shift(
        self,
        pattern: GaitPattern,
        duty: float,
        period: float,
        t: float,
        budget=None,
        candidates: int = 72,
    ) -> float:
        """The shift of `pattern` under which every leg's stance lasts closest to nominal.

        Legs on the ground count the stance they have already done; legs in the air
        count from their planned touchdown. A stance far longer than nominal would carry
        a foot out of its workspace, a far shorter one wastes a step. With a `budget`,
        a stance foot that would have to wait past it (the body would have to stop for
        it) costs far more than any mistiming.
        """
        nominal = duty * period
        budget = np.full(N_LEGS, math.inf) if budget is None else np.asarray(budget)
        best, best_cost = 0.0, math.inf
        for c in range(candidates):
            shift = self.phi + c / candidates
            cost = 0.0
            for i in range(N_LEGS):
                if self.swing[i]:
                    rest = max(0.0, self.t_td[i] - t)
                    earliest = self.phi + (rest + self.min_stance * nominal) / period
                    lift, _ = self._plan(i, earliest, pattern, duty, shift)
                    stance = (lift - self.phi) * period - rest
                else:
                    stood = t - self.t_down[i] if math.isfinite(self.t_down[i]) else 0.0
                    earliest = self.phi + max(0.0, self.min_stance * nominal - stood) / period
                    lift, _ = self._plan(i, earliest, pattern, duty, shift)
                    stance = stood + (lift - self.phi) * period
                    over = (lift - self.phi) * period - budget[i]
                    if over > 0:
                        cost += 100.0 * (1.0 + over / nominal)
                cost += ((stance - nominal) / nominal) ** 2
            if cost < best_cost - 1e-12:
                best, best_cost = shift, cost
        return best % 1.0

    # -- the tick ----------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        if self.stepping:
            self.phi += dt / self.period

    def due_touchdowns(self, t: float) -> list[int]:
        rows = zip(self.swing.tolist(), self.t_td.tolist(), strict=True)
        return [i for i, (sw, td) in enumerate(rows) if sw and t >= td - EPS]

    def due_liftoffs(self) -> list[int]:
        """Stance legs whose liftoff time has come, most overdue first."""
        if not self.stepping:
            return []
        phi, next_lift = self.phi, self.next_lift.tolist()
        rows = zip(self.swing.tolist(), next_lift, strict=True)
        due = [i for i, (sw, lift) in enumerate(rows) if not sw and phi >= lift - EPS]
        return sorted(due, key=lambda i: (next_lift[i], i)) if len(due) > 1 else due

    def touchdown(self, i: int, t: float) -> None:
        self.swing[i] = False
        self.t_down[i] = t
        self.swings_since_switch[i] += 1
        if self.stepping:
            # An early landing (foot switch) keeps the beat: the next liftoff is the one
            # after the beat this swing was meant to end on, not a cycle later.
            earliest = max(self._earliest(i, t, self.period, self.duty), self.beat_td[i] - EPS)
            self.next_lift[i], self.planned_td[i] = self._plan(
                i, earliest, self.pattern, self.duty, self.shift
            )

    def liftoff(self, i: int, t: float) -> float:
        """Lift leg i now; returns its swing duration, s."""
        nominal = self.swing_time
        rest = (self.planned_td[i] - self.phi) * self.period
        duration = min(max(rest, self.min_swing * nominal), nominal / self.min_swing)
        self.swing[i] = True
        self.t_lift[i], self.t_td[i] = t, t + duration
        self.beat_td[i] = (
            self.planned_td[i]
            if self.planned_td[i] - self.phi < 1.0
            else self.phi + duration / self.period
        )
        self.next_lift[i] = math.inf
        return duration

    def lift_now(self, i: int, t: float, duration: float) -> None:
        """Lift leg i now for `duration` s outside the pattern (not stepping: re-placing
        a foot before walking)."""
        self.swing[i] = True
        self.t_lift[i], self.t_td[i] = t, t + duration
        self.beat_td[i] = self.phi
        self.next_lift[i] = math.inf

    def put_down(self, i: int, t: float, duration: float) -> None:
        """Leg i is in the air (found so at start): the second half of a swing, ending
        in `duration` s (progress 0.5 now)."""
        self.lift_now(i, t - duration, 2.0 * duration)

    def skip(self, i: int, t: float) -> None:
        """Leg i need not step (already where it would land): plan its next beat."""
        self.t_down[i] = t
        self.swings_since_switch[i] += 1
        self.next_lift[i], self.planned_td[i] = self._plan(
            i, self.phi + self.min_stance * self.duty + EPS, self.pattern, self.duty, self.shift
        )

    def progress(self, i: int, t: float) -> float:
        """Swing progress u of leg i, 0 at liftoff, 1 at touchdown."""
        span = self.t_td[i] - self.t_lift[i]
        return 1.0 if span <= 0 else min(1.0, max(0.0, (t - self.t_lift[i]) / span))

    def cut_swing(self, i: int, t: float, remaining: float) -> None:
        """Make leg i's swing end within `remaining` s (stop: put the foot down)."""
        if self.swing[i] and self.t_td[i] > t + remaining:
            u = self.progress(i, t)
            # keep u continuous: stretch the start so that progress(t) stays u
            self.t_td[i] = t + remaining
            self.t_lift[i] = t - u * remaining / max(1e-9, 1.0 - u) if u < 1 else t

    def hold_swing(self, i: int, t: float, u: float, remaining: float) -> None:
        """Keep leg i in the air at progress u, `remaining` s before its touchdown: a swing
        that times itself (stepping over an edge, feeling down for ground)."""
        self.t_td[i] = t + remaining
        self.t_lift[i] = t - u * remaining / (1.0 - u)

    @property
    def transitioning(self) -> bool:
        return math.isfinite(self.switched_at) and 0 in self.swings_since_switch.tolist()

    def leg_phases(self, t: float) -> tuple[list[float], list[float]]:
        """`leg_phase` of every leg (the tick's output), on the plan read once."""
        swing, t_lift, t_td = self.swing.tolist(), self.t_lift.tolist(), self.t_td.tolist()
        next_lift, t_down = self.next_lift.tolist(), self.t_down.tolist()
        d, phases, times = self.duty, [], []
        for i in range(N_LEGS):
            if swing[i]:
                span = t_td[i] - t_lift[i]
                u = 1.0 if span <= 0 else min(1.0, max(0.0, (t - t_lift[i]) / span))
                phases.append(d + u * (1.0 - d))
                times.append(max(0.0, t_td[i] - t))
            elif not self.stepping or not math.isfinite(next_lift[i]):
                phases.append(0.0)
                times.append(0.0)
            else:
                to_lift = max(0.0, (next_lift[i] - self.phi) * self.period)
                stood = t - t_down[i] if math.isfinite(t_down[i]) else 0.0
                total = stood + to_lift
                phases.append(d * stood / total if total > 0 else 0.0)
                times.append(to_lift)
        return phases, times

    def leg_phase(self, i: int, t: float) -> tuple[float, float]:
        """(phase 0..1 in the leg's cycle, s until its next touchdown or liftoff)."""
        d = self.duty
        if self.swing[i]:
            u = self.progress(i, t)
            return d + u * (1.0 - d), max(0.0, self.t_td[i] - t)
        if not self.stepping or not math.isfinite(self.next_lift[i]):
            return 0.0, 0.0
        to_lift = max(0.0, (self.next_lift[i] - self.phi) * self.period)
        stood = t - self.t_down[i] if math.isfinite(self.t_down[i]) else 0.0
        total = stood + to_lift
        return (d * stood / total if total > 0 else 0.0), to_lift


def _first_leg(p: GaitPattern, duty: float) -> int:
    """The leg whose swing opens the pattern's cycle (first tripod / rear right)."""
    lifts = np.mod(np.asarray(p.offsets) - (1.0 - duty) + 1e-9, 1.0)
    return int(np.argmin(lifts))
