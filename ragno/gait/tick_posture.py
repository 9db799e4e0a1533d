"""The gait tick's posture (step 1 of `ragno.gait.engine`), and what depends on it.

The tilt filtered, the body height ramped, the servos' sag estimated, the terrain and
attitude followed through the stance feet; the neutral points, each leg's step height
(the femur's reach, the servos' speed), the feet home, the CoM in the level frame."""

from __future__ import annotations

import math
import struct

import numpy as np

from ragno.gait.floats import array_sum, clip, mask_any, rounding_cell
from ragno.gait.footing import LIFT_KEY_DECIMALS, max_lift, stance_at
from ragno.gait.stride import CycleSpec
from ragno.gait.terrain import DZ_MAX
from ragno.gait.tick import Sensors
from ragno.robot import stability
from ragno.robot.geometry import ROBOT

HOME_TOL = 0.002  # m: a foot this close to its neutral point need not step
SAG_GAIN = 2.0  # 1/s, bandwidth of the sag estimate
SAG_MAX = 0.025  # m
HEIGHT_TOL = 0.005  # m: a body this close to a height is at it (settled, sitting)
# a step the servos follow in place at this share of their speed limit: the rest is the
# walking's (the stride limiter scales a command to it)
SERVO_LIFT_HEADROOM = 0.95
STEP_LIMIT_TOL = 5e-4  # m: a step height lowered by less than this is not reported
SERVO_STEP_DECIMALS, SERVO_GZ_DECIMALS = 4, 3  # `_servo_lift`'s cache: 0.1 mm, 1 mm
CLIMB_SLOPE_DEG = 20.0  # the steepest walk-plane pitch a climb uses (reach.POSTURE_PITCH_DEG)


class PostureMixin:
    """Methods of GaitEngine; see the module doc."""

    def _posture(self, dt: float, sn: Sensors, contacts, halted: bool, read_dt: float):
        """Tilt filtered, body height ramped, sag estimated, terrain and attitude followed.
        Returns (the goal height, how far the nominal ground moved in body z)."""
        s = self.s
        self.level.update(dt, sn.tilt)
        sitting = self.height.h < s.sit_height + HEIGHT_TOL
        if self.action == "sit" and not mask_any(self.sched.swing):
            h_goal = s.sit_height
        elif halted:
            h_goal = self.height.h  # hold the stance as it is
        else:
            h_goal = s.body_height + self.climb.dz
        z_old = self.ground_z()
        self.height.update(dt, h_goal)
        self._update_sag(dt, sn, contacts)
        dz_ground = self.ground_z() - z_old
        leveling = s.leveling and not sitting and self.action != "sit"
        # A support plane under which not even standing still is walkable (a posture
        # misread at a start, say) is relaxed towards level, whatever the inclinometer,
        # and the sag estimate decays.
        unwalkable = self.limit is not None and not self.limit.standing_ok
        if unwalkable:
            self.sag *= 1.0 - min(1.0, SAG_GAIN * dt)
        if not (halted and not mask_any(self.sched.swing)):  # holding a stance: nothing moves
            rates = None if unwalkable else self.level.rates(leveling, s.level_gain)
            self._follow_terrain(dt, contacts, rates, read_dt)
        return h_goal, dz_ground

    def _follow_terrain(self, dt: float, contacts, rates, read_dt: float) -> None:
        """The support plane through the stance feet; the attitude leveled at `rates`
        (None: relaxed to the plane)."""
        s = self.s
        hold = self._reach_down(dt)
        climbing = self.climb.climbing
        moved = self.terrain.update(
            dt,
            self.feet,
            ~self.sched.swing,
            contacts,
            rates,
            s.level_gain,
            math.radians(CLIMB_SLOPE_DEG if climbing else s.level_max_deg),
            search_dt=read_dt,
            tilt_goal=self.climb.b_goal,
            hold=hold,
        )
        if any(moved):
            self.holds.shift(*moved)
            for so in self.over.values():
                so.shift(*moved)
        # Going down, climbing or not, a foot that finds no ground feels for it by the
        # stance search (`Terrain`): the climb sequence's step down does not get the body
        # over the edge yet, and feeling down in the air did worse than the search.
        if s.climb:
            self.terrain.exhausted[:] = False

    def _update_sag(self, dt: float, sn: Sensors, contacts) -> None:
        """The paper's potentiometer loop: stance feet measured higher than commanded
        (the servos give under load) are commanded that much lower."""
        if sn.joints is None or not sn.state_ok:
            return
        loaded = (~self.sched.swing & (True if contacts is None else contacts)).tolist()
        if loaded.count(True) < 3:
            return
        meas = sn.feet_body()
        # The servo error under load, filtered (not integrated: a servo deadband would
        # wind an integral up for ever); np.mean's sum and division in floats
        rows = zip(loaded, meas.tolist(), self.feet.tolist(), strict=True)
        errs = [m[2] - f[2] for on, m, f in rows if on]
        err = array_sum(errs) / len(errs)
        a = min(1.0, SAG_GAIN * dt)
        self.sag = float(clip(self.sag + a * (err - self.sag), 0.0, SAG_MAX))

    def _posture_key(self) -> bytes:
        # what the neutral points and step heights depend on, bit for bit (a -0.0 is
        # not a 0.0 here): they are computed once per posture, not per call
        return struct.pack("2d", self.height.h, self.sag) + self.terrain.plane.tobytes()

    def neutral_points(self) -> np.ndarray:
        """(6, 3) where the stance feet are centred: the neutral stance on the ground,
        moved along the support plane's tilt as a rotation would (on a leveled slope the
        feet stay under their hips along the ground normal, not straight below them).
        Read-only (computed once per posture)."""
        key = self._posture_key()
        if key != self._neutral_key:
            _, b, c = self.terrain.plane.tolist()
            # stance_at's points moved along the tilt, in floats (numpy's operations)
            n = np.array(
                [
                    (x - b * z, y - c * z, z)
                    for x, y, z in stance_at(self.height.h + self.sag).tolist()
                ]
            )
            n.setflags(write=False)
            self._neutral, self._neutral_key = n, key
        return self._neutral

    def lift_heights(self) -> tuple[float, ...]:
        """(6,) each leg's step height: the setting, or what the leg reaches at its
        swing apex (over its neutral point, on the support plane). Computed once per
        posture and step height."""
        sched = self.sched
        key = (self._posture_key(), self.strat.step_height, sched.pattern.name, sched.duty)
        key += (sched.period,)
        if key == self._lifts_key:
            return self._lifts
        n, gz = self.neutral_points(), self.ground_z()
        a, b, c = self.terrain.plane.tolist()  # Terrain.predict's operations, the plane read once
        heights = [
            -(gz + float(min(max(a + b * x + c * y, -DZ_MAX), DZ_MAX))) + ROBOT.foot_radius
            for x, y, _ in n.tolist()
        ]
        # the answer depends on these figures rounded (`max_lift`'s keys, `_servo_lift`'s
        # gz; its step is the lifts'): kept while each stays inside the cell it was
        # rounded in (`floats.rounding_cell`), with the same settings
        figures = (*heights, gz)
        same = (self.s, self.limiter, *key[1:])
        kept = self._lifts_kept
        if (
            kept is not None
            and all(a is b or a == b for a, b in zip(kept[0], same, strict=True))
            and all(lo < v < hi for v, (lo, hi) in zip(figures, kept[1], strict=True))
        ):
            self._lifts_key = key
            return self._lifts
        lifts = [float(min(self.strat.step_height, max_lift(h)[i])) for i, h in enumerate(heights)]
        servo = self._servo_lift(min(lifts), gz)
        self._servo_limited = servo < min(lifts) - STEP_LIMIT_TOL
        self._lifts, self._lifts_key = tuple(min(v, servo) for v in lifts), key
        cells = [
            rounding_cell(round(v, LIFT_KEY_DECIMALS), 0.5 * 10.0**-LIFT_KEY_DECIMALS)
            for v in heights
        ]
        cells.append(rounding_cell(round(gz, SERVO_GZ_DECIMALS), 0.5 * 10.0**-SERVO_GZ_DECIMALS))
        self._lifts_kept = (same, cells)
        return self._lifts

    def _servo_lift(self, step: float, gz: float) -> float:
        """The highest step (inf: `step` itself) whose swing the servos follow in place: the
        pattern's swing time fixes how fast a foot must rise and fall, and a step the
        joints cannot follow even standing still would leave the stride limiter no
        walkable command at all (a gait raised by the strategy would stand for good)."""
        sched = self.sched
        # rounded (0.1 mm, 1 mm), so the posture creeping on rough ground hits the cache:
        # the answer is inf (no cap: the step kept to the bit) unless the servos bind
        step, gz = round(step, SERVO_STEP_DECIMALS), round(gz, SERVO_GZ_DECIMALS)
        key = (sched.pattern.name, sched.duty, sched.period, gz, step)
        hit = self._servo_lifts.get(key)
        if hit is not None:
            return hit
        most = SERVO_LIFT_HEADROOM * self.s.joint_speed_max
        lift = step
        for k in range(5):  # the joint speed grows about linearly with the lift
            spec = CycleSpec(sched.pattern, sched.duty, sched.period, lift, gz, self.s.stride)
            ev = self.limiter.evaluate(np.zeros((1, 3)), spec)
            fast = float(ev["speed"][0].max()) if ev["reach_ok"][0].all() else 0.0
            if fast <= most:
                lift = math.inf if k == 0 else lift
                break
            lift *= 0.98 * most / fast
        if len(self._servo_lifts) > 64:
            self._servo_lifts.clear()
        self._servo_lifts[key] = lift
        return lift

    def lift_for(self, i: int) -> float:
        """Leg i's step height (`lift_heights`)."""
        return self.lift_heights()[i]

    def home(self) -> np.ndarray:
        """(6,) bool: stance feet at their neutral points (xy)."""
        # np.linalg.norm of the xy offsets (sqrt of x^2 + y^2), in floats
        rows = zip(
            self.feet.tolist(),
            self.neutral_points().tolist(),
            self.sched.swing.tolist(),
            strict=True,
        )
        return np.array(
            [
                not sw and math.sqrt((x - nx) * (x - nx) + (y - ny) * (y - ny)) < HOME_TOL
                for (x, y, _), (nx, ny, _), sw in rows
            ]
        )

    def _com_level(self) -> np.ndarray:
        return stability.center_of_mass(self.q) @ self.level.rot_lb.T
