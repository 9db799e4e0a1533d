"""A foot that finds no ground reaches down for it as far as the leg goes, the body lowering.

A mixin of `GaitEngine`. A swing that lands without contact searches down in stance
(`ragno.gait.terrain`): the first `SEARCH_FREE` with the body walking on (the ground is
often a few mm low), deeper with the body waiting for the foot (a step down). The foot
goes on down while the leg reaches lower from the body as it stands; at its reach the
body is lowered and pitched for it (the least move on `reach.posture_for`'s grid that
keeps every stance foot in reach and the body's underside above the ground the stance
feet stand on), and the attitude follows the plane through the stance feet (the walk
plane, `ClimbPosture`) until the feet stand on one plane again. When no move lets the leg
reach lower, or it has searched `SEARCH_MAX`, there is no ground within its range: the
search is exhausted and the foot is handled as over a hole (`ragno.gait.holes`: it bears
nothing, probes back, and says so). The place is remembered (`Voids`, carried with the
body); a second foot that finds no ground within its reach near one is at a drop deeper
than the legs reach, not over a hole it can step past: the walk towards it is refused
(reported in the clamp reason), the body backs off until no foot's neutral point is over
it, and the robot stands there; a command away from it walks.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait import guard, walkplane
from ragno.gait.terrain import SEARCH_FREE, SEARCH_MAX
from ragno.gait.trajectory import carry
from ragno.robot import kinematics, reach
from ragno.robot.geometry import LEG_NAMES, ROBOT

# m a foot has felt below its expected ground before it bears nothing: on flat ground a
# touchdown is often read a few ticks before its contact (a foot that has gone deeper is
# in the air: over a step down, say)
BEAR_DEPTH = 0.005

DEEPER = 0.01  # m below the foot a leg at its reach asks the posture for
STEP = 0.003  # m: a leg that reaches this much lower can go on down as it stands
UNDER_CLEAR = 0.008  # m the body's underside is kept above the ground of its stance feet
STEP_LOWER = 0.015  # m: a foot this much lower than another stands past an edge of its ground
WALK_PLANE = 0.0  # rad: pitch against the walk plane while a foot reaches down (parallel)
VOID_NEAR = 0.04  # m: a foot finding no ground this close to a remembered place: a drop
VOID_CLEAR = 0.03  # m every neutral point is kept from a drop the walk was refused at
VOID_RANGE = 0.5  # m: places farther than this from the body are forgotten
RETREAT_SPEED = 0.02  # m/s the body backs off a refused drop at
LOWER_WAIT = 1.5  # s a foot at its reach waits for the body to lower before it gives up
# m: the deepest drop this body walks down with its underside UNDER_CLEAR above the upper
# ground, its feet at their neutral points (`walkable_drop`: the front legs reach 81 mm
# down from over the top, the rear legs leave a top 79 mm up), and what feet standing off
# their neutral points add (a foot finding ground farther below the highest foot is said)
DROP_WALKABLE, DROP_TOL = 0.08, 0.01


class Voids:
    """Places (body-frame xy, carried with the body) where a foot found no ground within its
    reach; `drop` marks those a second foot confirmed."""

    def __init__(self):
        self.pts = np.zeros((0, 2))
        self.drop = np.zeros(0, dtype=bool)

    def add(self, xy, drop: bool = False) -> bool:
        """Remember xy (`drop`: known to be one); True if it confirms an earlier place."""
        p = np.asarray(xy, dtype=float)[:2]
        near = np.hypot(*(self.pts - p).T) < VOID_NEAR if len(self.pts) else np.zeros(0, bool)
        confirmed = bool(near.any()) or drop
        self.pts = np.concatenate([self.pts[~near], p[None]])
        self.drop = np.concatenate([self.drop[~near], [confirmed or bool(self.drop[near].any())]])
        return confirmed

    def carry(self, twist, dt: float) -> None:
        if len(self.pts) and np.any(twist):
            p3 = np.column_stack([self.pts, np.zeros(len(self.pts))])
            self.pts = carry(p3, twist, dt)[:, :2]
            keep = np.hypot(*self.pts.T) < VOID_RANGE
            self.pts, self.drop = self.pts[keep], self.drop[keep]

    def drops(self) -> np.ndarray:
        return self.pts[self.drop]


class DescentMixin:
    """Methods of GaitEngine; see the module doc."""

    def _reach_down(self, dt: float) -> np.ndarray:
        """(6,) bool: searching legs that hold this tick (the body is moving for them).
        A leg at its reach asks the posture to lower; none that lets it, or a foot that
        has gone no deeper for LOWER_WAIT with the body moving for it: exhausted."""
        ter, hold = self.terrain, np.zeros(len(self.feet), dtype=bool)
        for i in list(self._deep):
            if not ter.searching[i]:
                if not ter.exhausted[i] and not self.sched.swing[i]:
                    below = self._below_highest(i)
                    # said, not acted on: refused once the foot bears the body (or when
                    # its search passed that depth, which the readings' lag overshoots on
                    # a 0.08 m step) the robot fell or refused what it walks down
                    drop = below > DROP_WALKABLE + DROP_TOL
                    self._events.append(
                        f"{LEG_NAMES[i]} found ground {1000 * ter.depth(i):.0f} mm down"
                        f" ({1000 * below:.0f} mm below the highest foot)"
                        + (": deeper than the body walks down" if drop else "")
                    )
                del self._deep[i]
        for i in np.flatnonzero(ter.searching & ~self.sched.swing):
            depth = ter.depth(i)
            if depth >= SEARCH_MAX:
                continue  # the terrain ends it
            if depth > SEARCH_FREE - 1e-9 and i not in self._deep:
                self._deep[i] = [depth, 0.0]
                self._events.append(
                    f"{LEG_NAMES[i]}: no ground within {1000 * SEARCH_FREE:.0f} mm:"
                    " reaching down for it, the body waiting"
                )
                if not self.climb.climbing:
                    self.climb.want(self.climb.dz, WALK_PLANE)  # the walk plane, meanwhile
            lower = self.feet.copy()
            lower[i, 2] -= STEP
            if guard.reachable(lower)[i]:
                continue
            hold[i] = True
            stalled = False
            if i in self._deep:
                rec = self._deep[i]
                rec[:] = [depth, 0.0] if depth > rec[0] + 1e-4 else [rec[0], rec[1] + dt]
                stalled = rec[1] > LOWER_WAIT
            if stalled or not self._lower_for(i):
                ter.give_up(i)
                drop = self.voids.add(self.feet[i, :2])
                self._events.append(
                    f"{LEG_NAMES[i]}: no ground within its reach"
                    f" ({1000 * depth:.0f} mm below where it was expected)"
                    + (
                        ": a drop deeper than the legs reach, the walk towards it refused"
                        if drop
                        else ""
                    )
                )
        return hold

    def _bearing(self) -> np.ndarray:
        """(6,) bool: the feet that may hold the body up: not one still feeling for its
        ground (down where it was expected, no contact yet: in the air over a step down,
        say), nor one that found none. A leg lifts only if the others hold the body."""
        ter = self.terrain
        deep = ter.searching.copy()
        for i in np.flatnonzero(deep) if np.count_nonzero(deep) else ():
            deep[i] = ter.depth(i) > BEAR_DEPTH
        return ~deep & ~ter.exhausted & ~ter.void

    def _below_highest(self, i: int) -> float:
        """m foot i stands below the highest foot on the ground (level frame)."""
        ter = self.terrain
        ground = ~self.sched.swing & ~ter.searching & ~ter.exhausted & ~ter.void
        if not ground.any():
            return 0.0
        z = (self.feet @ self.level.rot_lb.T)[:, 2]
        return float(z[ground].max() - z[i])

    def _refuse_drops(self, want: np.ndarray) -> np.ndarray:
        """The twist asked for; one that walks towards a refused drop only turns, and while a
        foot's neutral point is within VOID_CLEAR of one the body backs off it instead."""
        drops = self.voids.drops()
        self._refused = ""
        if not len(drops):
            return want
        n = self.neutral_points()[:, :2]
        d = np.hypot(*(n[:, None] - drops[None]).transpose(2, 0, 1))  # (6, k)
        leg, k = np.unravel_index(np.argmin(d), d.shape)
        away = -drops[k] / max(float(np.hypot(*drops[k])), 1e-9)
        if d[leg, k] < VOID_CLEAR:
            self._refused = (
                f"refused: a drop deeper than the legs reach under {LEG_NAMES[leg]}: backing off"
            )
            return np.array([RETREAT_SPEED * away[0], RETREAT_SPEED * away[1], 0.0])
        toward = -float(np.dot(want[:2], away))
        if toward <= 0.0:
            return want
        self._refused = f"refused: a drop deeper than the legs reach ahead of {LEG_NAMES[leg]}"
        return np.array([0.0, 0.0, want[2]])  # stands (it may turn)

    def _lower_for(self, i: int) -> bool:
        """Lower and pitch the body so that leg i reaches DEEPER below its foot (the
        climb posture's offsets); False if no move on the grid allows it."""
        stance = ~self.sched.swing
        ter = self.terrain
        ground = stance & ~ter.searching & ~ter.exhausted & ~ter.void
        point = self.feet[i].copy()
        point[2] -= DEEPER
        mv = _lowering(self.feet, stance, i, point, ground, self.level.rot_lb)
        if mv is None:
            return False
        dz, dpitch = mv
        lowered = self.height.h + dz - self.s.body_height
        if lowered < -walkplane.DZ_MAX:
            return False  # as low as the body goes for a leg
        self.climb.want(lowered, float(self.terrain.plane[1]) + dpitch)
        return True

    def _searching_deep(self) -> str:
        """Why the body waits: a stance foot searching deeper than SEARCH_FREE ("" none)."""
        ter = self.terrain
        for i in np.flatnonzero(ter.searching & ~self.sched.swing):
            if ter.depth(i) > SEARCH_FREE:
                return f"waiting: {LEG_NAMES[i]} feels for ground {1000 * ter.depth(i):.0f} mm down"
        return ""


def _lowering(feet, stance, leg: int, point, ground, rot_lb) -> tuple[float, float] | None:
    """(dz, dpitch): the least body move on `reach.posture_for`'s grid that lowers the body
    (dz <= 0) and lets leg `leg` reach `point` with every stance foot in reach and the
    body's underside UNDER_CLEAR above the ground (`ground`: (6,) bool, the feet standing
    on it; `rot_lb`: level <- body)."""
    dz, pitch, _ = reach._GRID
    keep = dz <= 0.0
    dz, pitch = dz[keep], pitch[keep]
    fm = reach.moved_points(np.asarray(feet, dtype=float), dz, pitch)  # (n, 6, 3)
    pm = reach.moved_points(np.asarray(point, dtype=float)[None], dz, pitch)[:, 0]
    poses = fm.copy()
    poses[:, leg] = pm
    _, ok = kinematics.joints_from_feet_body(poses, raise_on_error=False)
    need = np.asarray(stance, bool).copy()
    need[leg] = False
    good = ok[:, leg] & ok[:, need].all(axis=1)
    good &= underside_clear(feet, ground, dz, pitch, rot_lb) >= UNDER_CLEAR
    k = np.flatnonzero(good)
    return (float(dz[k[0]]), float(pitch[k[0]])) if len(k) else None


def _underside(dz, pitch) -> np.ndarray:
    """(n, k, 3) points on the body's underside moved by (dz, pitch), in the body frame
    before the move (`reach.moved_points`' inverse)."""
    sx, sy, sz = ROBOT.body_size
    u, v = np.meshgrid(np.linspace(-sx / 2, sx / 2, 7), np.array([-sy / 2, sy / 2]))
    x, y = u.ravel()[None], v.ravel()[None]
    c, s = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
    z = -sz / 2
    return np.stack(
        [c * x + s * z, np.broadcast_to(y, (len(c), x.size)), -s * x + c * z + dz[:, None]],
        axis=-1,
    )


def underside_clear(feet, ground, dz, pitch, rot_lb) -> np.ndarray:
    """(n,) m the body's underside, moved by each (dz, pitch), stands above the ground the
    feet `ground` stand on: each such foot's ground reaches along level x up to the
    nearest foot standing lower by STEP_LOWER (an edge may be right at it), beyond that
    it is not counted (inf: no ground known)."""
    rot = np.asarray(rot_lb, dtype=float)
    g = np.asarray(feet, dtype=float)[np.asarray(ground, bool)] @ rot.T  # (j, 3) level
    if not len(g):
        return np.full(len(dz), math.inf)
    gx, gz = g[:, 0], g[:, 2] - ROBOT.foot_radius
    u = _underside(np.asarray(dz, float), np.asarray(pitch, float)) @ rot.T  # (n, k, 3)
    ux, uz = u[..., 0], u[..., 2]
    r = ROBOT.foot_radius
    # j covers a point at x unless a foot l lower than j by STEP_LOWER stands between
    # (the edge between them may be right at l, one foot radius off it)
    lower = gz[None, :] < gz[:, None] - STEP_LOWER  # (j, l)
    xk = ux[..., None]  # (n, k, 1) against j
    far = xk + np.sign(xk - gx) * r  # the point pushed a foot radius away from j
    lo, hi = np.minimum(gx, far), np.maximum(gx, far)  # (n, k, j)
    between = (gx[None, None, None, :] >= lo[..., None]) & (
        gx[None, None, None, :] <= hi[..., None]
    )  # (n, k, j, l)
    blocked = (between & lower[None, None]).any(axis=-1)  # (n, k, j)
    height = np.where(blocked, -math.inf, gz[None, None, :]).max(axis=-1)  # (n, k)
    return (uz - height).min(axis=1)
