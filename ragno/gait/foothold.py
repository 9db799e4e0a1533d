"""Footholds: where the feet found ground (follow the leader), and the step-over swing.

All in the body frame, heights as terrain offsets dz (foot z minus the nominal ground
z, `ragno.gait.terrain`), so the posture's moves keep them where they are on the ground.

* `Footholds`: the ground heights feet landed on, carried with the body like stance
  feet; a later leg whose swing target is near one expects that height there (the
  leader found the step; the followers lift for it before they meet its edge).
* `StepOver`: the swing over an edge, the foothold search of a legged robot: up first
  (backed off the edge it met, if it met one), across at that height once the body's
  posture lets the leg reach it, then down until the foot switch closes — below the
  expected ground too, as far as the leg reaches (a missed contact).
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait.trajectory import carry

HOLD_RADIUS = 0.04  # m: a foothold this close to a swing target is where it lands
HOLD_NEAR = 0.08  # m: on uneven ground, the nearest foothold this close tells the ground
HOLD_STEP = 0.015  # m: a foothold this far off the support plane is a step (else: plane)
HOLD_KEEP = 24  # footholds remembered (the oldest are forgotten)
HOLD_RANGE = 0.5  # m: footholds farther than this from the body are forgotten
RETREAT = 0.012  # m a foot that met an edge backs off before it rises
CLEARANCE = 0.015  # m an apex is kept above the ground it crosses to
RISE_SPEED = 0.12  # m/s, the step-over's vertical speeds
DESCEND_SPEED = 0.08
CROSS_SPEED = 0.12  # m/s across
POSTURE_WAIT = 3.0  # s a risen foot waits for the posture before it crosses anyway
NEAR = 1e-4  # m: arrived


class Footholds:
    """Ground the feet found: (k, 3) body-frame x, y and terrain offset dz."""

    def __init__(self):
        self.pts = np.zeros((0, 3))

    def add(self, xy, dz: float) -> None:
        p = np.array([[float(xy[0]), float(xy[1]), float(dz)]])
        near = np.hypot(*(self.pts[:, :2] - p[0, :2]).T) < 0.5 * HOLD_RADIUS
        self.pts = np.concatenate([self.pts[~near], p])[-HOLD_KEEP:]

    def carry(self, twist, dt: float) -> None:
        if len(self.pts) and np.any(twist):
            self.pts[:, :2] = carry(self.pts, twist, dt)[:, :2]
            self.pts = self.pts[np.hypot(self.pts[:, 0], self.pts[:, 1]) < HOLD_RANGE]

    def shift(self, da: float, db: float, dc: float) -> None:
        """The terrain offsets moved by the plane (da + db x + dc y): so do the footholds."""
        if len(self.pts):
            self.pts[:, 2] += da + db * self.pts[:, 0] + dc * self.pts[:, 1]

    def expected(self, xy, plane_dz: float, uneven: bool = False) -> float:
        """The ground offset expected at xy: the nearest foothold within HOLD_RADIUS if it
        is a step off the support plane's `plane_dz` there, else plane_dz. On uneven
        ground (the stance feet on more than one level, where a plane through them
        says little of any one place) the nearest foothold within HOLD_NEAR."""
        if not len(self.pts):
            return plane_dz
        d = np.hypot(self.pts[:, 0] - xy[0], self.pts[:, 1] - xy[1])
        k = int(np.argmin(d))
        if uneven and d[k] < HOLD_NEAR:
            return float(self.pts[k, 2])
        if d[k] < HOLD_RADIUS and abs(self.pts[k, 2] - plane_dz) > HOLD_STEP:
            return float(self.pts[k, 2])
        return plane_dz


class StepOver:
    """One leg's swing over an edge: rise, cross, descend (terrain offsets, body frame).

    `start` is where the foot is (x, y, dz), `target` where it should land (x, y, dz of
    the ground expected there), `apex` the dz it rises to. The engine advances it with
    `step(dt, ready)` (ready: the posture lets the leg reach the apex over the target)
    and ends it at the foot switch or when the leg reaches no lower (`reached_bottom`).
    """

    def __init__(self, start, target, apex: float, bumped: bool):
        self.p = np.array(start, dtype=float)
        self.target = np.array(target, dtype=float)
        self.apex = float(apex)
        self.bumped = bumped
        self.phase = "rise"
        self.waited = 0.0
        if bumped:  # back off the edge it met, away from where it was going
            d = self.target[:2] - self.p[:2]
            n = math.hypot(*d)
            if n > NEAR:
                self.back = self.p[:2] - RETREAT * d / n
            else:
                self.back = self.p[:2].copy()
        else:
            self.back = self.p[:2].copy()

    def shift(self, da: float, db: float, dc: float) -> None:
        for v in (self.p, self.target):
            v[2] += da + db * v[0] + dc * v[1]
        self.apex += da + db * self.target[0] + dc * self.target[1]

    def raise_apex(self, apex: float) -> None:
        """It met the edge again on the way up or across: higher, from where it is."""
        self.apex = max(self.apex, float(apex))
        self.phase = "rise"
        self.back = self.p[:2].copy()

    def step(self, dt: float, ready: bool) -> np.ndarray:
        """Advance by dt; returns the foot (x, y, dz)."""
        p = self.p
        if self.phase == "rise":
            p[:2] = _towards(p[:2], self.back, CROSS_SPEED * dt)
            p[2] = min(self.apex, p[2] + RISE_SPEED * dt)
            if p[2] >= self.apex - NEAR and np.allclose(p[:2], self.back, atol=NEAR):
                self.waited += dt
                if ready or self.waited >= POSTURE_WAIT:
                    self.phase, self.waited = "cross", 0.0
        elif self.phase == "cross":
            p[2] = min(self.apex, p[2] + RISE_SPEED * dt)
            p[:2] = _towards(p[:2], self.target[:2], CROSS_SPEED * dt)
            if np.allclose(p[:2], self.target[:2], atol=NEAR):
                self.phase, self.waited = "descend", 0.0
        else:
            p[2] -= DESCEND_SPEED * dt  # on below the expected ground: a missed contact
        return p.copy()

    def stuck(self, dt: float) -> None:
        """The leg could not go where this swing went next (out of reach): after
        POSTURE_WAIT it makes do with the height it has (rising), or comes down where it
        is (crossing)."""
        self.waited += dt
        if self.waited >= POSTURE_WAIT:
            self.apex = float(self.p[2])
            self.phase = "descend" if self.phase == "cross" else "cross"
            self.waited = 0.0

    @property
    def below_expected(self) -> bool:
        return self.phase == "descend" and self.p[2] < self.target[2]


def _towards(a: np.ndarray, b: np.ndarray, d: float) -> np.ndarray:
    v = b - a
    n = math.hypot(*v)
    return b.copy() if n <= d else a + v * (d / n)
