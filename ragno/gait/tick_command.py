"""The gait tick's command (step 2 of `ragno.gait.engine`): the twist the pattern can walk.

The strategy on the foot switches' events, the commanded twist clamped to what the
present pattern can walk (the stride limiter, its spec on a grid so that its cache hits
while the posture creeps), acceleration-limited; stepping started or stopped."""

from __future__ import annotations

import functools
import math

import numpy as np

from ragno.gait.floats import clip, mask_any, rounding_cell
from ragno.gait.patterns import pattern
from ragno.gait.strategy import AUTO, BODY
from ragno.gait.stride import CycleSpec
from ragno.robot import kinematics
from ragno.robot.geometry import LEG_NAMES

MOVING = 1e-4  # m/s, rad/s: a twist component beyond this is motion
HALT_ACCEL = 3  # halting, the body slows at this many times the acceleration limits
TILT_STEPS = 2  # per degree: the limiter's attitude grid (its cache hits while it creeps)
SPEC_DECIMALS = 3  # the limiter's grid for heights (m) and plane slopes: to a thousandth
ROT_DECIMALS = 6  # and for the attitude matrix


@functools.lru_cache(maxsize=1024)
def _grid_rotation(roll_deg: float, pitch_deg: float) -> tuple:
    """The limiter's attitude (level <- body) at a grid point, as CycleSpec holds it."""
    rot = kinematics.rpy_matrix(np.radians([roll_deg, pitch_deg, 0.0]))
    return tuple(map(tuple, np.round(rot, ROT_DECIMALS)))


def _tilt_step(rad: float) -> float:
    """np.round(np.degrees(rad) * TILT_STEPS) / TILT_STEPS of a float: the same bits
    (round half to even, the sign of a zero kept)."""
    return _tilt_step_of(math.degrees(rad) * TILT_STEPS) / TILT_STEPS


def _tilt_step_of(x: float) -> float:
    """np.round(x) of a float (`_tilt_step` before its division)."""
    if not math.isfinite(x):
        return float(np.round(x))
    return math.copysign(float(round(x)), x)


def moving(v: np.ndarray) -> bool:
    """A twist (3,) with a component beyond MOVING (np.any(np.abs(v) > MOVING))."""
    return any(abs(x) > MOVING for x in v.tolist())


class CommandMixin:
    """Methods of GaitEngine; see the module doc."""

    def _strategy(self, t: float, dt: float, contacts) -> list[str]:
        """Own foot-switch events (and in gait auto the body's) into the policy, and the
        walk at its caution level."""
        out = []
        sched = self.sched
        seen = self.readings.new_swing_progress() if self.s.strategy_source != "reflex" else None
        if seen is not None:
            for leg, kind, detail in self.watch.update(*seen, contacts):
                if self.policy.observe(t, leg, kind):
                    out.append(f"{LEG_NAMES[leg]} {kind} contact ({detail})")
        if self.s.gait == AUTO and sched.stepping:
            slope = math.atan(math.hypot(*self.terrain.plane[1:]))
            for kind, detail in self.ground.update(
                dt, self.level.tilt, slope, math.radians(self.s.level_max_deg)
            ):
                if self.policy.observe(t, BODY, kind):
                    out.append(f"{kind} ({detail})")
        why = self.policy.update(t, dt, sched.period, sched.stepping)
        if why is None:
            return out
        old, self.strat = self.strat, self.policy.strategy(self.s.gait, self.s.step_height)
        out.append(f"strategy {why}: {self.strat.describe().split(' (')[0]}")
        return out + self._set_pattern(pattern(self.strat.gait), t, f"gait {old.gait} -> ")

    def _command(self, dt: float, halted: bool) -> np.ndarray:
        """The commanded twist clamped to what the present pattern can walk (`limit`, with
        the reason), then acceleration-limited into `v_state`. Returns the clamped goal."""
        s = self.s
        walking = self.action == "walk" and not halted and not self.recovering
        want = self.strat.speed_scale * self.v_cmd if walking else np.zeros(3)
        want = self._refuse_drops(want)
        self.limit = self.limiter.limit(want, self._spec())
        goal = self.limit.twist
        k = HALT_ACCEL if halted else 1
        # v_state += np.clip(goal - v_state, -acc, acc), acc = accel * dt * k, in floats
        self.v_state[:] = [
            v + clip(g - v, -(a * dt * k), a * dt * k)
            for g, v, a in zip(
                goal,
                self.v_state.tolist(),
                (s.max_accel, s.max_accel, s.max_yaw_accel),
                strict=True,
            )
        ]
        return np.array(goal, dtype=float)

    def _spec(self) -> CycleSpec:
        # rounded, so that the limiter's cache hits while the posture creeps; the last
        # spec is taken again while each of its figures stays inside the cell it was
        # rounded in (`floats.rounding_cell`), which is most ticks
        sched = self.sched
        _, b, c = self.terrain.plane.tolist()
        raw = (min(self.lift_heights()), self.ground_z(), b, c)
        tilt = tuple(math.degrees(v) * TILT_STEPS for v in self.level.tilt.tolist())
        same = (sched.pattern, sched.duty, sched.period, self.s.stride)
        kept = self._spec_kept
        if (
            kept is not None
            and all(a is b for a, b in zip(kept[0], same, strict=True))
            and all(lo < v < hi for v, (lo, hi) in zip(raw + tilt, kept[1], strict=True))
        ):
            return kept[2]
        heights = [round(v, SPEC_DECIMALS) for v in raw]
        steps = [_tilt_step_of(v) for v in tilt]
        spec = CycleSpec(
            sched.pattern,
            sched.duty,
            sched.period,
            heights[0],
            heights[1],
            self.s.stride,
            (heights[2], heights[3]),
            _grid_rotation(*(v / TILT_STEPS for v in steps)),
        )
        cells = [rounding_cell(r, 0.5 * 10.0**-SPEC_DECIMALS) for r in heights]
        cells += [rounding_cell(r, 0.5) for r in steps]
        self._spec_kept = (same, cells, spec)
        return spec

    def _start_or_stand(self, t, goal, halted: bool, settled: bool, still: bool, home):
        """Start stepping at the body height asked for (standing up first, then the feet
        home); stand once still with every foot down, home (or halted)."""
        sched = self.sched
        if (
            not halted
            and not sched.stepping
            and settled
            and not self.recovering
            and (moving(goal) or False in home.tolist())
        ):
            sched.start(t)
            return ["stepping"]
        if (
            sched.stepping
            and still
            and not mask_any(sched.swing)
            and (halted or not mask_any(~home))
        ):
            sched.halt()
            return ["standing"]
        return []
