"""The stability guard: whether a leg may lift, and how fast the body may move meanwhile.

Static stability is kept by construction, not checked after the fact:

* `lift_scale`: a leg lifts only if no neighbour is in the air, the pattern's swing
  count is not exceeded, and the feet left on the ground keep the centre of mass inside
  their polygon by `lift_margin` for the whole swing; if that holds only with the body
  slowed (1/2, 1/4, stopped), the swing is allowed with that speed cap;
* `governor`: every tick, the largest scale of the body twist that keeps each stance foot
  reachable until its liftoff and the margin above half the lift margin.

Margins are measured in the gravity-aligned frame (inclinometer), feet and CoM from the
commanded pose: `ragno.robot.stability.polygon_margin`, batched.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait.floats import clip
from ragno.gait.patterns import N_LEGS, NEIGHBOURS
from ragno.gait.trajectory import carry, carry_legs
from ragno.robot import kernels, kinematics, stability
from ragno.robot.geometry import LEG_NAMES

LOOKAHEAD = 0.12  # s
ELBOW = kinematics.elbow_sign("up")  # the IK's elbow, as the kernels take it
NEIGH = [
    [b for a, b in NEIGHBOURS if a == i] + [a for a, b in NEIGHBOURS if b == i]
    for i in range(N_LEGS)
]


def margin(feet, support: np.ndarray, com_l, rot_lb: np.ndarray):
    """Support margin (...,) of feet (..., 6, 3) (body frame) with legs `support` (6,)."""
    feet = np.asarray(feet)
    if np.count_nonzero(support) < 3:
        return np.full(feet.shape[:-2], -math.inf) if feet.ndim > 2 else -math.inf
    feet_l = feet @ rot_lb.T
    if feet.ndim == 2 and kernels.ready:  # one pose (every tick): the kernel, read in place
        m = kernels.margin_one(com_l, feet_l, support)
        if m is not None:
            return m
    m = stability.polygon_margin(com_l, feet_l, support)
    return m if feet.ndim > 2 else float(m)


def reachable(feet) -> np.ndarray:
    """(..., 6) bool: feet (..., 6, 3) in the body frame within reach and joint limits."""
    _, ok = kinematics.joints_from_feet_body(feet, raise_on_error=False)
    return ok


def lift_scale(
    i: int,
    feet,
    swing: np.ndarray,
    max_swing: int,
    twist,
    duration: float,
    com_l,
    rot_lb,
    lift_margin: float,
    resting: bool = False,
    bearing: np.ndarray | None = None,
) -> float | None:
    """None if leg i may not lift now, else the body speed scale its swing needs.
    `bearing` (6,) bool: the stance feet that hold the body (default all): a foot still
    feeling for its ground bears nothing, and the others must hold the body without it."""
    if np.count_nonzero(swing) >= max_swing or any(swing[j] for j in NEIGH[i]):
        return None
    if resting:
        return 1.0  # the body rests on the ground
    support = ~swing if bearing is None else ~swing & bearing
    support[i] = False
    # the margin is concave along a straight body motion: its ends and middle suffice
    scales = np.array([1.0, 0.5, 0.25, 0.0])
    taus = np.array([0.0, 0.5 * duration, duration])
    fut = carry(feet, scales[:, None, None, None] * np.asarray(twist), taus[None, :, None])
    ok = np.all(margin(fut, support, com_l, rot_lb) >= lift_margin, axis=-1)
    good = np.flatnonzero(ok)
    return float(scales[good[0]]) if len(good) else None


def governor(
    feet,
    stance: np.ndarray,
    twist,
    to_lift: np.ndarray,
    dt: float,
    com_l,
    rot_lb,
    lift_margin: float,
) -> tuple[float, str]:
    """(scale, reason): the body speed every stance foot and the margin allow."""
    twist = np.asarray(twist, dtype=float)
    if not any(abs(v) > 1e-9 for v in twist.tolist()) or np.count_nonzero(stance) < 3:
        return 1.0, ""
    now = margin(feet, stance, com_l, rot_lb)
    floor = min(0.5 * lift_margin, now)
    # np.clip(np.where(np.isfinite(to_lift), to_lift, LOOKAHEAD), 0, LOOKAHEAD) + dt, in floats
    tau = np.array(
        [
            clip(v if math.isfinite(v) else LOOKAHEAD, 0.0, LOOKAHEAD) + dt
            for v in np.asarray(to_lift, dtype=float).tolist()
        ]
    )
    # the full speed first, alone: it usually passes, and the slower ones are not needed
    if _full_speed_ok(feet, stance, twist, tau, com_l, rot_lb, floor):
        return 1.0, ""
    scales = np.array([1.0, 0.75, 0.5, 0.25])
    tws = scales[:, None, None] * twist[None, None, :]  # (4, 1, 3)
    ok = reachable(carry(feet, tws, tau[None, :]))  # (4, 6)
    m = margin(carry(feet, tws, LOOKAHEAD), stance, com_l, rot_lb)
    reason = ""
    for k, g in enumerate(scales):
        if not np.all(ok[k][stance]):
            bad = int(np.flatnonzero(stance & ~ok[k])[0])
            reason = f"slowing: leg {LEG_NAMES[bad]} at its reach limit"
            continue
        if m[k] < floor - 1e-6:
            reason = "slowing: support margin"
            continue
        return float(g), reason
    return 0.0, reason


def _full_speed_ok(feet, stance, twist, tau, com_l, rot_lb, floor: float) -> bool:
    """Every stance foot reachable at its liftoff (tau) and the margin LOOKAHEAD on above
    `floor`, at the full twist: carry's operations on the one twist (compiled, or in
    floats), the same bits either way."""
    if kernels.ready:
        ok, ahead = kernels.carry_reach(feet, twist, tau, LOOKAHEAD, ELBOW, kinematics.ik_consts())
        m = margin(ahead, stance, com_l, rot_lb)
        return bool(ok[stance].all()) and not m < floor - 1e-6
    ok = reachable(carry_legs(feet, twist, tau)[None])  # (1, 6)
    ahead = carry_legs(feet, twist, np.full(len(feet), LOOKAHEAD))[None]
    m = margin(ahead, stance, com_l, rot_lb)
    return bool(np.all(ok[0][stance])) and not m[0] < floor - 1e-6
