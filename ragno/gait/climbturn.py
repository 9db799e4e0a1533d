"""A rear leg crossing with the body turned: the feet re-placed for it, the body turned in steps.

A rear hip's yaw range stops its foot short of reaching ahead of the hip, so on a high
step a rear leg cannot cross with the body straight (`stepplan`'s limit: 0.06 m). Turned
away from that leg's side, the body points the leg's reachable sector along its path. A
turn of 10-30 degrees about the body's centre moves the front feet 50-100 mm relative to
their hips, more than their reach leaves: the turn is made in TURN_STEP increments, each
foot first re-placed (one at a time, the other five holding the body) on its own ground
at its neutral point under the next increment's pose, then the body turned to it. The
goal is a pose from which the leg's crossing swing is reachable, the body clear of the
edge and the other five feet, at their neutral points under it, holding the body by the
margin. The same turn brings the body back straight once it is over (`turn_to`).
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait import stepplan as sp

TURN_STEP = math.radians(5.0)  # rad the body turns between re-placements
MOVE_STEP = 0.02  # m it moves between them
GOAL_DX = (0.0, -0.02, 0.02, -0.04, -0.06, -0.08, -0.10)  # m: body x tried for the turned goal
# m: body x tried for the second rear leg's goal (the first one's foot on the top: the
# body is often past the poses it crosses from, or short of them)
SECOND_DX = (0.0, -0.02, 0.02, -0.04, 0.04, -0.06, 0.06, -0.08)
MAX_GOALS = 6  # turned goals tried, the best first
PASSES = 3  # rounds of re-placing the feet for the next increment
# m further out (negative: in) the first rear foot may step for the second to cross
ROOM_OUT = (0.0, 0.02, 0.04, -0.01, -0.02, -0.03)
CROSS_PAST = (0.03, 0.02, 0.01, 0.001)  # m past the edge's strip a crossing rear foot lands


def home(leg: int, pose, edge: sp.Edge, foot) -> np.ndarray:
    """Leg's neutral point under `pose`, on the ground its foot stands on now (kept off the
    edge's strips on that side; a rear foot near a step up, below it, no further from it
    than now: it crosses later)."""
    p = sp.to_c(sp._NEUTRAL[leg][None], pose)[0]
    d_now, d = float(edge.dist(foot[:2])), float(edge.dist(p[:2]))
    n = np.asarray(edge.n)
    top = (d_now >= 0) == (edge.height > 0)
    keep = sp.EDGE_KEEP if top else sp.EDGE_KEEP_LOW
    if d_now >= 0 and d < keep:
        p[:2] += (keep + 1e-3 - d) * n
    elif d_now < 0 and d > -keep:
        p[:2] -= (keep + 1e-3 + d) * n
    elif -sp.CROSS_ZONE < d_now < 0 and leg in sp.REAR_LEGS and d < d_now:
        p[:2] += (d_now - d) * n
    p[2] = float(edge.ground(p[:2])) + sp._R
    return p


def _homes(pose, feet, edge: sp.Edge, legs) -> np.ndarray:
    out = feet.copy()
    for j in legs:
        out[j] = home(j, pose, edge, feet[j])
    return out


def turn_to(pose, feet, edge: sp.Edge, goal, legs=range(6)):
    """Actions that turn (and move) the body from `pose` to `goal`, the feet `legs`
    re-placed under each increment first: (actions, pose, feet), or None if a move fails."""
    pose, feet = np.asarray(pose, float).copy(), np.asarray(feet, float).copy()
    goal = np.asarray(goal, float)
    k = max(
        1,
        math.ceil(abs(goal[3] - pose[3]) / TURN_STEP),
        math.ceil(abs(goal[0] - pose[0]) / MOVE_STEP),
    )
    start = pose.copy()
    out: list = []
    six = np.ones(6, bool)
    for s in range(1, k + 1):
        nxt = start + (s / k) * (goal - start)
        _replace(pose, feet, edge, nxt, legs, out)
        if not sp.path_ok(pose, feet, six, edge, pose, nxt):
            return None
        out.append(sp.BodyMove(nxt))
        pose = nxt
    return out, pose, feet


def _replace(pose, feet, edge: sp.Edge, nxt, legs, out: list) -> None:
    """The feet `legs` re-placed at home under pose `nxt`, the furthest off first, each
    swing reachable at `pose` with the other five holding it (feet updated, the swings
    appended to `out`). A foot that cannot yet is tried again once others have moved: a
    far foot often needs its neighbours under the body before it may lift."""
    six = np.ones(6, bool)
    todo = sorted(legs, key=lambda j: -_off(j, nxt, feet, edge))
    for _ in range(PASSES):
        left = []
        for j in todo:
            tgt = home(j, nxt, edge, feet[j])
            if np.linalg.norm(tgt[:2] - feet[j, :2]) < sp.STEP_MIN / 2:
                continue
            five = six.copy()
            five[j] = False
            path = sp.swing_path(feet[j], tgt, edge)
            if (
                sp.swing_reachable(path, pose[None], j)[0]
                and sp.check_poses(pose[None], feet, five, edge).ok[0]
            ):
                out.append(sp.Swing(j, path))
                feet[j] = tgt
            else:
                left.append(j)
        if len(left) == len(todo):
            return
        todo = left


def _off(j: int, pose, feet, edge: sp.Edge) -> float:
    return float(np.linalg.norm(home(j, pose, edge, feet[j])[:2] - feet[j, :2]))


def homes_many(leg: int, poses, edge: sp.Edge, foot) -> np.ndarray:
    """`home` of one leg under many poses (n, 4): (n, 3)."""
    p = sp.to_c_many(sp._NEUTRAL[leg][None], poses)[:, 0, :]
    d_now, d = float(edge.dist(foot[:2])), edge.dist(p[:, :2])
    n = np.asarray(edge.n)
    top = (d_now >= 0) == (edge.height > 0)
    keep = sp.EDGE_KEEP if top else sp.EDGE_KEEP_LOW
    if d_now >= 0:
        p[:, :2] += np.maximum(keep + 1e-3 - d, 0.0)[:, None] * n
    else:
        p[:, :2] -= np.maximum(keep + 1e-3 + d, 0.0)[:, None] * n
        if leg in sp.REAR_LEGS and d_now > -sp.CROSS_ZONE:
            p[:, :2] += np.maximum(d_now - edge.dist(p[:, :2]), 0.0)[:, None] * n
    p[:, 2] = edge.ground(p[:, :2]) + sp._R
    return p


def to_strip(p, edge: sp.Edge) -> np.ndarray:
    """Points (..., 3) on the lower side of a step up moved on to the edge's strip there
    (as near the edge as a foot that crosses from it stands)."""
    p = np.array(p, dtype=float)
    gap = -(sp.EDGE_KEEP_LOW + 1e-3) - edge.dist(p[..., :2])
    p[..., :2] += np.maximum(gap, 0.0)[..., None] * np.asarray(edge.n)
    return p


def _goals(
    leg: int, pose, feet, edge: sp.Edge, yaws, keep=(), dxs=GOAL_DX, near=False
) -> list[np.ndarray]:
    """Turned poses from which `leg` crosses, every foot (the crossing one too, on its own
    ground; `near`: on the edge's strip ahead of it) at home under them but the feet
    `keep` (where they stand), the other five holding the body; the best first."""
    five = np.ones(6, bool)
    five[leg] = False
    g = np.concatenate([sp._grid(pose[0] + dx, None, yaws) for dx in dxs])
    g = g[sp.clearance(g, edge) >= sp.CLEARANCE]
    f = np.stack(
        [
            np.broadcast_to(feet[j], (len(g), 3)) if j in keep else homes_many(j, g, edge, feet[j])
            for j in range(6)
        ],
        axis=1,
    )
    if near:
        f[:, leg] = to_strip(f[:, leg], edge)
    ok = sp.check_poses(g, f, five, edge).ok
    g, f = g[ok], f[ok]
    ok = sp.check_poses(g, f, np.ones(6, bool), edge).ok
    g, f = g[ok], f[ok]
    # straighter and nearer first
    order = np.argsort(np.abs(g[:, 3]) + 2.0 * np.abs(g[:, 0] - pose[0]), kind="stable")
    found = []
    for k in order:
        if _crossing(leg, g[k], f[k], edge) is not None:
            found.append(g[k])
            if len(found) >= MAX_GOALS:
                break
    return found


def _crossing(leg: int, pose, feet, edge: sp.Edge):
    """`leg`'s crossing swing reachable at `pose` (the furthest foothold first), or None."""
    for tgt in cross_targets(leg, edge, feet[leg]):
        path = sp.swing_path(feet[leg], tgt, edge)
        if sp.swing_reachable(path, pose[None], leg)[0]:
            return path
    return None


def cross_targets(leg: int, edge: sp.Edge, foot) -> list[np.ndarray]:
    """Footholds past the edge for a rear foot crossing from `foot`: CROSS_PAST beyond the
    edge's strip (the furthest first), straight across or further out (OUTWARD_REAR)."""
    n = np.asarray(edge.n)
    side = 1.0 if sp._NEUTRAL[leg, 1] > 0 else -1.0
    out = []
    for past in CROSS_PAST:
        for w in sp.OUTWARD_REAR:
            p = np.asarray(foot, float).copy()
            p[:2] += (sp.EDGE_KEEP + past - float(edge.dist(foot[:2]))) * n
            p[1] += side * w
            p[2] = float(edge.ground(p[:2])) + sp._R
            out.append(p)
    return out


def turn_cross(leg: int, pose, feet, edge: sp.Edge, yaws) -> list | None:
    """The actions that turn the body to a pose from which rear `leg` crosses, and its
    crossing swing; None if no turn does it. The second rear leg to cross: the first
    one's foot on the top stays where it is (it cannot reach ahead of its hip: re-placed
    under the next pose it would not stand), the body may also stay straight, and the
    crossing leg steps up to the edge's strip first (it crosses from as near as it can).
    If that does not do it, the first rear foot first steps back to the top's strip and
    out or in (`ROOM_OUT`): a few millimetres of it decide whether the second crosses."""
    other = sp.REAR_LEGS[1 - sp.REAR_LEGS.index(leg)]
    if not edge.dist(feet[other, :2]) > 0:
        return _turn_cross(leg, pose, feet, edge, yaws, (), GOAL_DX)
    yaws = np.concatenate([[0.0], yaws])
    got = _turn_cross(leg, pose, feet, edge, yaws, (other,), SECOND_DX)
    if got is not None:
        return got
    for step, moved in _make_room(other, pose, feet, edge):
        got = _turn_cross(leg, pose, moved, edge, yaws, (other,), SECOND_DX)
        if got is not None:
            return [step, *got]
    return None


def _turn_cross(leg: int, pose, feet, edge: sp.Edge, yaws, keep, dxs) -> list | None:
    """`turn_cross` with the feet `keep` where they stand and the body x `dxs` tried."""
    five = np.ones(6, bool)
    five[leg] = False
    second = bool(keep)
    legs = [j for j in range(6) if j not in keep]
    for goal in _goals(leg, pose, feet, edge, yaws, keep, dxs, near=second):
        got = turn_to(pose, feet, edge, goal, legs)
        if got is None:
            continue
        acts, p, f = got
        if second and (got := _to_strip(leg, p, f, edge)) is not None:
            acts, f = acts + got[0], got[1]
        path = _crossing(leg, p, f, edge)
        if path is not None and sp.check_poses(p[None], f, five, edge).ok[0]:
            return [*acts, sp.Swing(leg, path)]
    return None


def _make_room(leg: int, pose, feet, edge: sp.Edge):
    """Rear `leg`'s foot on the top stepping back to the top's strip and out or in, each step
    reachable with the other five holding the body: (Swing, feet after it) each."""
    five = np.ones(6, bool)
    five[leg] = False
    if not sp.check_poses(pose[None], feet, five, edge).ok[0]:
        return
    side = 1.0 if sp._NEUTRAL[leg, 1] > 0 else -1.0
    for w in ROOM_OUT:
        tgt = feet[leg].copy()
        tgt[:2] -= (float(edge.dist(tgt[:2])) - sp.EDGE_KEEP - 1e-3) * np.asarray(edge.n)
        tgt[1] += side * w
        if np.linalg.norm(tgt[:2] - feet[leg, :2]) < sp.STEP_MIN / 2:
            continue
        path = sp.swing_path(feet[leg], tgt, edge)
        if sp.swing_reachable(path, pose[None], leg)[0]:
            moved = feet.copy()
            moved[leg] = tgt
            yield sp.Swing(leg, path), moved


def _to_strip(leg: int, pose, feet, edge: sp.Edge):
    """Leg's step on to the edge's strip ahead of it, the other five holding the body:
    ([Swing], feet), or None (there already, or it cannot)."""
    tgt = to_strip(home(leg, pose, edge, feet[leg]), edge)
    if np.linalg.norm(tgt[:2] - feet[leg, :2]) < sp.STEP_MIN / 2:
        return None
    five = np.ones(6, bool)
    five[leg] = False
    path = sp.swing_path(feet[leg], tgt, edge)
    if not (
        sp.swing_reachable(path, pose[None], leg)[0]
        and sp.check_poses(pose[None], feet, five, edge).ok[0]
    ):
        return None
    feet = feet.copy()
    feet[leg] = tgt
    return [sp.Swing(leg, path)], feet


_STRAIGHT: dict[int, bool] = {}


def crosses_straight(height: float) -> bool:
    """A rear leg can cross a step up this high with the body straight (at some body x,
    height and pitch, from 50-80 mm behind the edge; the other feet not asked): the
    geometry's limit, 0.06 m on this robot (`tests/test_climb.py`)."""
    key = round(1000 * height)
    if key not in _STRAIGHT:
        e = sp.Edge(0.17, height)
        g = np.concatenate([sp._grid(x, None) for x in np.arange(0.22, 0.32, 0.01)])
        g = g[sp.clearance(g, e) >= sp.CLEARANCE]
        ok = False
        for back in (0.05, 0.06, 0.08):
            for y in (-0.111, -0.136):
                start = np.array([e.x - back, y, sp._R])
                tgt = np.array([e.x + sp.EDGE_KEEP, y, height + sp._R])
                ok = ok or bool(sp.swing_reachable(sp.swing_path(start, tgt, e), g, 5).any())
        _STRAIGHT[key] = ok
    return _STRAIGHT[key]
