"""A free-gait plan over a sensed edge (step up or down): one leg at a time, the body moved between.

Everything is in the climb frame C: the body's frame when the climb began, levelled, its
origin on the lower ground under the body (z up, x the body's forward). The ground is a
straight edge (`Edge`): height 0 on the near side, `height` beyond the line n·xy = x, and
any edges found past it (a staircase, `ragno.gait.edges`): a crossing is a step from one
tread to the next, the strips are kept either side of every edge, the plan is over past
the last one.
The body keeps y = 0 and no roll; its pose is (x, z, pitch up, yaw). A plan is a list of
`BodyMove` and `Swing` actions, each checked before it is taken:

* every stance foot reachable with SLACK rad to spare at each joint limit;
* the centre of mass inside the polygon of the feet on the ground by MARGIN (five feet
  while a leg swings);
* the body box's underside CLEARANCE above the ground and the top beside it;
* a swing foot rising straight up to APEX above the higher of its two grounds, across,
  and straight down (its tibia then passes over the edge, never into its face).

The plan is greedy: the body goes forward as far as the feet allow, at the height and
pitch (searched on a grid) that leave the joints the most room; when it cannot, the leg
furthest behind its neutral point steps as far ahead as it reaches, never onto a strip
EDGE_KEEP wide either side of the edge. It ends with every foot and the whole body beyond
the edge and the body level at its standing height over the far ground.

The body turns (yaw) only for a rear leg that cannot cross otherwise: the rear hips' yaw
range stops a rear foot short of reaching ahead of its hip, and the body turned away from
that leg's side points it more along the body's path (a right rear leg crosses 0.08 m with
the body turned ~15 degrees left, not straight; `ragno.gait.climbturn`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ragno.gait.edges import Edge
from ragno.robot import kinematics, stability
from ragno.robot.geometry import ROBOT, neutral_stance

SLACK = 0.04  # rad a stance joint keeps from its limit
SWING_SLACK = 0.02  # rad, along a swing path
MARGIN = 0.012  # m, static stability margin, six feet or five
CLEARANCE = 0.008  # m the body's underside keeps above the ground
APEX = 0.010  # m a swing foot rises above the higher of its two grounds
SHORT = 0.008  # m short of the edge line a crossing foot is at its apex
EDGE_KEEP = 0.02  # m: no foothold nearer the edge than this on the top (its corner)
# m, on the lower side: a foot crossing from (to) there rises (comes down) on a diagonal
EDGE_KEEP_LOW = 0.06
BEYOND = 0.025  # m the body's rear is past the edge when the climb is over
Z_RANGE = (0.050, 0.140)  # m, body heights over the lower ground (`_floor`)
PITCH_MAX = math.radians(24.0)  # rad either way
# the poses searched round the present one: each move changes the posture a little
Z_STEPS = np.arange(-0.02, 0.0201, 0.005)
PITCH_STEPS = np.radians(np.arange(-8.0, 8.01, 2.0))
ADVANCE = (0.03, 0.02, 0.012, 0.006, 0.003)  # m the body tries to move forward at once
# m past its neutral point a foot steps to, the furthest it reaches; the last short of it (a
# foot left far behind its hip, a front one as the body moves over the top, steps less far)
STEP_AHEAD = (0.07, 0.06, 0.05, 0.04, 0.03, 0.02, 0.01, 0.0, -0.02, -0.04, -0.06)
MAX_ACTIONS = 400
CROSS_ZONE = 0.10  # m: a foot this near the edge (behind it) may cross it
CREEP = 0.01  # m the body moves at once while a foot is there
BACK_OFF = (0.01, 0.02, 0.03)  # m the body may move back for a leg to step (`_back_and_step`)
APPROACH_UP, APPROACH_DOWN = 0.046, 0.03  # m the front feet start behind an edge up, down
APPROACH_MAX = 0.04  # m the body moves at most to get there
OUTWARD = (0.0, 0.025)  # m a foothold may be put further out than the neutral point
SLACK_ENOUGH = 0.25  # rad: more room than this at every joint is no better
PLANE_WEIGHT = 0.5  # per rad off the walk plane's pitch (and per 50 mm off its height)
YAW_WEIGHT = 1.0  # per rad the body is turned: straight is better
# rad the body may turn for a rear leg that cannot cross straight (away from its side)
YAW_CROSS = np.radians((10.0, 15.0, 20.0, 25.0, 30.0))
YAW_STEPS = np.radians(np.arange(-6.0, 6.01, 3.0))  # round a turned body's yaw
OUTWARD_REAR = (0.0, 0.025, 0.05, 0.075)  # m: a turned rear leg's footholds, further out
REAR_LEGS = (2, 5)
STEP_MIN = 0.01  # m: a step shorter than this is no step
PATH_STEP, PATH_TURN = 0.005, math.radians(2.0)  # a body move is checked at least this often
_R = ROBOT.foot_radius
_NEUTRAL = neutral_stance()
_LO, _HI = kinematics.JOINT_LIMITS[:, 0], kinematics.JOINT_LIMITS[:, 1]


@dataclass
class BodyMove:
    pose: np.ndarray  # (x, z, pitch up) to go to


@dataclass
class Swing:
    leg: int
    path: np.ndarray  # (k, 3) C-frame waypoints: start, up, across, down (the target)


def rotation(pitch_up, yaw=None) -> np.ndarray:
    """(..., 3, 3) world <- body for a pitch nose up and a yaw (rad)."""
    p = np.asarray(pitch_up, dtype=float)
    y = np.zeros_like(p) if yaw is None else np.broadcast_to(np.asarray(yaw, float), p.shape)
    rpy = np.stack([np.zeros_like(p), -p, y], axis=-1)
    return kinematics.rpy_matrix(rpy)


def _rot(pose) -> np.ndarray:
    return rotation(pose[..., 2], pose[..., 3])


def to_body(feet_c, pose) -> np.ndarray:
    """C-frame points (..., k, 3) into the body frame of poses (..., 4)."""
    pose = np.asarray(pose, dtype=float)
    t = np.stack([pose[..., 0], np.zeros_like(pose[..., 0]), pose[..., 1]], axis=-1)
    return (np.asarray(feet_c) - t[..., None, :]) @ _rot(pose)


def to_c(feet_b, pose) -> np.ndarray:
    """Body-frame points (k, 3) into C for one pose."""
    pose = np.asarray(pose, dtype=float)
    return np.asarray(feet_b) @ _rot(pose).T + np.array([pose[0], 0.0, pose[1]])


def joint_slack(feet_b) -> tuple[np.ndarray, np.ndarray]:
    """(q (..., 18), slack (..., 6)): each leg's least room to a joint limit, rad (-1: the
    foot is out of reach)."""
    q, ok = kinematics.joints_from_feet_body(feet_b, raise_on_error=False)
    qq = q.reshape(q.shape[:-1] + (6, 3))
    room = np.minimum(qq - _LO, _HI - qq).min(axis=-1)
    return q, np.where(ok & np.isfinite(room), room, -1.0)


def _underside(n: int = 25) -> np.ndarray:
    sx, sy, sz = ROBOT.body_size
    u, v = np.meshgrid(np.linspace(-sx / 2, sx / 2, n), np.array([-sy / 2, 0.0, sy / 2]))
    return np.stack([u.ravel(), v.ravel(), np.full(u.size, -sz / 2)], axis=-1)


_UNDER = _underside()


def clearance(pose, edge: Edge) -> np.ndarray:
    """(...,) the least height of the body's underside over the ground under it, m."""
    pts = to_c_many(_UNDER, pose)
    return (pts[..., 2] - edge.ground(pts[..., :2])).min(axis=-1)


def to_c_many(pts_b, pose) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    t = np.stack([pose[..., 0], np.zeros_like(pose[..., 0]), pose[..., 1]], axis=-1)
    return pts_b @ np.swapaxes(_rot(pose), -1, -2) + t[..., None, :]


def margin(q, feet_c, stance, pose) -> np.ndarray:
    """(...,) static margin of the CoM over the stance feet's polygon, m."""
    com_b = stability.center_of_mass(q)
    com = to_c_many(com_b[..., None, :], pose)[..., 0, :]
    return stability.polygon_margin(com[..., :2], feet_c[..., :2], stance)


@dataclass
class Check:
    ok: np.ndarray
    slack: np.ndarray  # (...,) least stance slack


def check_poses(poses, feet_c, stance, edge: Edge, floors=None) -> Check:
    """Whether the stance feet hold each pose (reach, margin, body clearance); `floors`:
    (slack, clearance, margin) asked instead of SLACK, CLEARANCE, MARGIN."""
    slack_min, clear_min, margin_min = (SLACK, CLEARANCE, MARGIN) if floors is None else floors
    poses = np.asarray(poses, dtype=float)
    fb = to_body(np.broadcast_to(feet_c, poses.shape[:-1] + (6, 3)), poses)
    q, sl = joint_slack(fb)
    least = np.where(stance, sl, np.inf).min(axis=-1)
    ok = (least >= slack_min) & (clearance(poses, edge) >= clear_min)
    m = np.full(ok.shape, -np.inf)
    if ok.any():
        fc = np.broadcast_to(feet_c, poses.shape[:-1] + (6, 3))
        m[ok] = margin(q[ok], fc[ok], stance, poses[ok])
    return Check(ok & (m >= margin_min), least)


def _floors(a, feet_c, stance, edge: Edge) -> tuple[float, float, float]:
    """The checks a move from pose a must keep: SLACK, CLEARANCE, MARGIN, or what a has if
    that is less (a start short of one: the plan re-anchored on the robot, lower than it
    had it, say; it may move as long as it gets no worse there)."""
    a = np.asarray(a, dtype=float)
    fb = to_body(feet_c, a)
    q, sl = joint_slack(fb)
    slack = float(np.where(stance, sl, np.inf).min())
    clear = float(clearance(a[None], edge)[0])
    m = float(margin(q[None], np.asarray(feet_c)[None], stance, a[None])[0])
    return min(SLACK, slack), min(CLEARANCE, clear), min(MARGIN, m)


def _floor(edge: Edge, feet_c) -> float:
    """The ground the body's heights are counted from: the tread before the edge the
    rearmost foot has still to cross (the last edge's, all crossed; one edge: the lower
    ground)."""
    j = min(int(edge.tread(feet_c[:, :2]).min()), len(edge.more))
    return edge.bases()[j]


def _grid(x: float, near, yaws=None, floor: float = 0.0) -> np.ndarray:
    """The poses at body x round `near` (None: the whole range, coarser), at the yaws given
    (None: near's yaw, and round it if the body is turned; straight for the whole range),
    the body's heights Z_RANGE over `floor`."""
    lo, hi = Z_RANGE[0] + floor, Z_RANGE[1] + floor
    if near is None:
        zs = np.arange(lo, hi + 1e-9, 0.005)
        ps = np.radians(np.arange(-24.0, 24.01, 3.0))
        ys = np.zeros(1) if yaws is None else np.asarray(yaws, float)
    else:
        zs, ps = near[1] + Z_STEPS, near[2] + PITCH_STEPS
        ys = np.asarray(yaws, float) if yaws is not None else _yaws_round(near[3])
    z, p, y = np.meshgrid(zs, ps, ys, indexing="ij")
    g = np.stack([np.full(z.size, x), z.ravel(), p.ravel(), y.ravel()], axis=-1)
    keep = (g[:, 1] >= lo) & (g[:, 1] <= hi) & (np.abs(g[:, 2]) <= PITCH_MAX)
    return g[keep]


def _yaws_round(yaw: float) -> np.ndarray:
    """A straight body stays straight; a turned one may turn a little either way (back)."""
    if abs(yaw) < 1e-9:
        return np.zeros(1)
    ys = yaw + YAW_STEPS
    return ys[np.abs(ys) <= YAW_CROSS[-1] + 1e-9]


def plane_posture(feet_c, stance, x: float) -> tuple[float, float]:
    """The body height and pitch the stance feet's walk plane asks at body x: the line
    through the feet (x, z) fitted, the standing height over it."""
    f = feet_c[stance]
    a, b = np.polyfit(f[:, 0], f[:, 2] - _R, 1) if np.ptp(f[:, 0]) > 1e-6 else (0.0, 0.0)
    pitch = math.atan(a)
    return float(a * x + b + ROBOT.body_height / math.cos(pitch)), pitch


class Poses:
    """A grid of poses at one body x with the checks of a stance done once (for all the
    footholds of a step)."""

    def __init__(self, x: float, near, feet_c, stance, edge: Edge, also=None, yaws=None):
        self.g = _grid(x, near, yaws, _floor(edge, feet_c))
        c = check_poses(self.g, feet_c, stance, edge)
        self.ok, self.slack = c.ok, c.slack
        if also is not None and self.ok.any():  # these stance feet must hold it too
            self.ok = self.ok & check_poses(self.g, feet_c, also, edge).ok
        zg, pg = plane_posture(feet_c, stance, x)
        self.fit = (
            np.minimum(self.slack, SLACK_ENOUGH)
            - PLANE_WEIGHT * (np.abs(self.g[:, 2] - pg) + np.abs(self.g[:, 1] - zg) / 0.05)
            - YAW_WEIGHT * np.abs(self.g[:, 3])
        )

    def best(self, swing_ok=None):
        """The feasible pose leaving the stance joints the most room, nearest the walk
        plane (None)."""
        ok = self.ok
        if swing_ok is not None and ok.any():
            ok = ok.copy()
            ok[ok] = swing_ok(self.g[ok])
        if not ok.any():
            return None
        return self.g[int(np.argmax(np.where(ok, self.fit, -np.inf)))]


def best_pose(x: float, near, feet_c, stance, edge: Edge):
    """The feasible pose at body x near the pose `near` (None: any) (`Poses.best`)."""
    return Poses(x, near, feet_c, stance, edge).best()


def path_ok(pose, feet_c, stance, edge, a, b, samples: int = 4) -> bool:
    """The straight move from pose a to b keeps every check (at least every PATH_STEP of
    x or z and PATH_TURN of pitch or yaw)."""
    d = np.abs(np.asarray(b, float) - np.asarray(a, float))
    need = max(d[0] / PATH_STEP, d[1] / PATH_STEP, d[2] / PATH_TURN, d[3] / PATH_TURN)
    samples = max(samples, math.ceil(need))
    u = np.linspace(0.0, 1.0, samples + 2)[1:-1, None]
    mid = a + u * (b - a)
    return bool(check_poses(mid, feet_c, stance, edge, _floors(a, feet_c, stance, edge)).ok.all())


def swing_path(start, target, edge: Edge) -> np.ndarray:
    """The swing's waypoints. A step across the edge goes diagonally between its lower
    end and a point SHORT of the edge line on the lower side at APEX over the top
    (straight up or down there would ask more of the leg than its reach band has), and
    straight up or down at its higher end; any other step rises to APEX over the higher
    of its ends at mid-step."""
    start, target = np.asarray(start, float), np.asarray(target, float)
    top = max(start[2], target[2])
    crossed = edge.crossed(start[:2], target[:2])
    if not crossed:
        mid = 0.5 * (start + target)
        mid[2] = top + APEX
        return np.array([start, mid, target])
    if len(crossed) > 1:  # over more than one edge: up, across, down
        z = max(top - _R, *(e.height for e, _ in crossed)) + _R + APEX
        return np.array([start, [*start[:2], z], [*target[:2], z], target])
    edge, base = crossed[0]
    ds, dt = float(edge.dist(start[:2])), float(edge.dist(target[:2]))
    z = max(top - _R, edge.height, base) + _R + APEX
    low_d = ds if start[2] < target[2] else dt
    u = (ds - math.copysign(_R + SHORT, low_d)) / (ds - dt)
    short = start + u * (target - start)
    short[2] = z
    if start[2] < target[2]:
        return np.array([start, short, [*target[:2], z], target])
    return np.array([start, [*start[:2], z], short, target])


def swing_reachable(path, poses, leg: int) -> np.ndarray:
    """(n,) the swing path of `leg` reachable at each pose, with SWING_SLACK."""
    u = np.linspace(0.0, 1.0, 7)[:, None]
    pts = np.concatenate([path[k] + u * (path[k + 1] - path[k]) for k in range(len(path) - 1)])
    fb = to_body(np.broadcast_to(pts[:, None, :], (len(pts), 6, 3)), poses[:, None, :])
    _, sl = joint_slack(fb)
    return (sl[..., leg] >= SWING_SLACK).all(axis=-1)


def targets(leg: int, pose, edge: Edge, here, outward=OUTWARD) -> list[np.ndarray]:
    """Footholds for `leg`, furthest ahead first (and for each, straight ahead of the
    neutral point, then further out: a hip yawed forward reaches further ahead with the
    foot out), at least STEP_MIN ahead of `here`, off the edge strips, on the ground."""
    out = []
    side = 1.0 if _NEUTRAL[leg, 1] > 0 else -1.0
    for a in STEP_AHEAD:
        for w in outward:
            nb = _NEUTRAL[leg].copy()
            nb[0] += a
            p = to_c(nb[None], pose)[0]
            p[1] = _NEUTRAL[leg, 1] + side * w
            if not _off_strips(p, edge):
                continue
            if p[0] < here[0] + STEP_MIN or any(np.allclose(p[:2], o[:2]) for o in out):
                continue
            p[2] = float(edge.ground(p[:2])) + _R
            out.append(p)
    return out


def _off_strips(p, edge: Edge) -> bool:
    """Foothold p kept off every edge's strips: short of one on its near side, as near it
    as allowed (p moved); False if it is in one on its far side."""
    for e, base in reversed(list(zip(edge.lines(), edge.bases(), strict=True))):
        rise = e.height - base
        d = float(e.dist(p[:2]))
        keep = EDGE_KEEP if (d >= 0) == (rise > 0) else EDGE_KEEP_LOW
        if abs(d) < keep:
            if d >= 0:
                return False
            # short of the edge's strip: as near it as allowed
            low = EDGE_KEEP if rise < 0 else EDGE_KEEP_LOW
            p[:2] -= (low + 1e-3 + d) * np.asarray(e.n)
    return True


def done(pose, feet_c, edge: Edge) -> bool:
    """Every foot past the (last) edge, the body's underside BEYOND it, and the points the
    gait centres the feet on (under the hips) EDGE_KEEP past it: the gait walks on from
    here."""
    edge = edge.last
    pts = to_c_many(_UNDER, pose)
    home = to_c(_NEUTRAL, pose)
    return bool(
        (edge.dist(feet_c[:, :2]) > 0).all()
        and edge.dist(pts[..., :2]).min() > BEYOND
        and edge.dist(home[:, :2]).min() > EDGE_KEEP
    )


def _behind(leg_order, pose, feet_c) -> list[int]:
    fb = to_body(feet_c, pose)
    return sorted(leg_order, key=lambda i: fb[i, 0] - _NEUTRAL[i, 0])


def _step(leg: int, pose, feet_c, edge: Edge, crossing: bool) -> list | None:
    """Leg `leg`'s step as far ahead as it goes (crossing the edge, or not), with the body
    move it needs first; None if it cannot step."""
    stance = np.ones(6, bool)
    five = stance.copy()
    five[leg] = False
    holds_now = bool(check_poses(pose[None], feet_c, five, edge).ok[0])
    got = _step_at(leg, pose, feet_c, edge, crossing, holds_now, None, OUTWARD)
    if got or not crossing or leg not in REAR_LEGS:
        return got
    # a rear leg that cannot cross straight: the body turned away from its side
    yaws = (1.0 if _NEUTRAL[leg, 1] < 0 else -1.0) * YAW_CROSS
    got = _step_at(leg, pose, feet_c, edge, crossing, False, yaws, OUTWARD_REAR)
    if got or edge.height <= 0:
        return got
    from ragno.gait import climbturn  # it builds on this module's checks

    # too high for a rear leg ever to cross straight: the turn now, before the body passes
    # the poses it turns from (lower steps keep it as the last resort)
    if not climbturn.crosses_straight(edge.height):
        return climbturn.turn_cross(leg, pose, feet_c, edge, yaws)
    return None


def _step_at(leg, pose, feet_c, edge: Edge, crossing: bool, holds_now, yaws, outward):
    """`_step` over the footholds `outward` allows, the body at the yaws given (None: as
    `_grid` has it)."""
    stance = np.ones(6, bool)
    five = stance.copy()
    five[leg] = False
    here = feet_c[leg]
    now = pose[None]
    grids: list[Poses] = []
    for tgt in targets(leg, pose, edge, here, outward):
        steps = abs(int(edge.tread(tgt[:2])) - int(edge.tread(here[:2])))
        if (steps != 0) != crossing or steps > 1:
            continue
        path = swing_path(here, tgt, edge)
        if holds_now and swing_reachable(path, now, leg)[0]:
            return [Swing(leg, path)]
        if not grids:
            grids = [
                Poses(pose[0], near, feet_c, five, edge, stance, yaws) for near in (pose, None)
            ]
        for grid in grids:
            new = grid.best(lambda g, path=path: swing_reachable(path, g, leg))
            if new is not None and path_ok(pose, feet_c, stance, edge, pose, new, samples=8):
                return [BodyMove(new), Swing(leg, path)]
    return None


def next_actions(pose, feet_c, edge: Edge) -> list | None:
    """The next actions: a leg that can cross the edge now steps over it (rearmost
    first); else the body goes forward; else the leg furthest behind steps. [] when
    over; None when stuck."""
    stance = np.ones(6, bool)
    if done(pose, feet_c, edge):
        return []
    d_feet = edge.ahead(feet_c[:, :2])
    near = [i for i in range(6) if -CROSS_ZONE < d_feet[i] < 0]
    for leg in _behind(near, pose, feet_c):
        got = _step(leg, pose, feet_c, edge, crossing=True)
        if got:
            return got
    # a leg that may cross soon: the body creeps, not to pass the poses it crosses from
    for d in ADVANCE if not near else [a for a in ADVANCE if a <= CREEP]:
        nxt = best_pose(pose[0] + d, pose, feet_c, stance, edge)
        if nxt is not None and path_ok(pose, feet_c, stance, edge, pose, nxt):
            return [BodyMove(nxt)]
    for leg in _behind(range(6), pose, feet_c):
        got = _step(leg, pose, feet_c, edge, crossing=False)
        if got:
            return got
    got = _turn_cross(pose, feet_c, edge, d_feet)
    return got if got is not None else _back_and_step(pose, feet_c, edge, near)


def _back_and_step(pose, feet_c, edge: Edge, near) -> list | None:
    """The last resort: the body a little back (the legs behind it, at their reach, get
    room to step), then a leg steps: crossing if it is near an edge, else ahead. The feet
    only go forward, so this cannot go round in circles."""
    stance = np.ones(6, bool)
    for back in BACK_OFF:
        for near_pose in (pose, None):
            nxt = best_pose(pose[0] - back, near_pose, feet_c, stance, edge)
            if nxt is None or not path_ok(pose, feet_c, stance, edge, pose, nxt):
                continue
            for crossing, legs in ((True, near), (False, range(6))):
                for leg in _behind(legs, nxt, feet_c):
                    got = _step(leg, nxt, feet_c, edge, crossing)
                    if got:
                        return [BodyMove(nxt), *got]
    return None


def _turn_cross(pose, feet_c, edge: Edge, d_feet) -> list | None:
    """The last resort of a step up too high for a rear leg to cross straight: a rear leg
    below crosses with the body turned, the feet re-placed for the turn (`climbturn`);
    None if none does (lower steps: the search is long, and a straight crossing exists)."""
    from ragno.gait import climbturn  # it builds on this module's checks

    if edge.height <= 0 or climbturn.crosses_straight(edge.height):
        return None
    for leg in REAR_LEGS:
        if d_feet[leg] < 0:
            yaws = (1.0 if _NEUTRAL[leg, 1] < 0 else -1.0) * YAW_CROSS
            got = climbturn.turn_cross(leg, pose, feet_c, edge, yaws)
            if got:
                return got
    return None


def plan(pose, feet_c, edge: Edge, max_actions: int = MAX_ACTIONS) -> tuple[list, str]:
    """The whole sequence from here (actions, '' or why it stops short)."""
    pose, feet = np.asarray(pose, float).copy(), np.asarray(feet_c, float).copy()
    out: list = []
    while len(out) < max_actions:
        nxt = next_actions(pose, feet, edge)
        if nxt is None:
            return out, f"stuck at body x {pose[0]:.3f} m"
        if not nxt:
            return out, ""
        for a in nxt:
            if isinstance(a, BodyMove):
                pose = a.pose
            else:
                feet[a.leg] = a.path[-1]
            out.append(a)
    return out, "too many actions"


def settle(pose, feet_c, edge: Edge) -> list:
    """Once over: the feet under the hips, then the body level at its standing height
    over the far ground (what the feet hold of it)."""
    pose, feet = np.asarray(pose, float).copy(), np.asarray(feet_c, float).copy()
    out: list = []
    if abs(pose[3]) > 1e-6:  # a turned body straightened first, the feet re-placed for it
        from ragno.gait import climbturn

        for u in (1.0, 0.75, 0.5, 0.25):
            got = climbturn.turn_to(pose, feet, edge, [*pose[:3], (1.0 - u) * pose[3]])
            if got is not None:
                out += got[0]
                pose, feet = got[1], got[2]
                break
    _replace_all(pose, feet, edge, out)
    goal = np.array([pose[0], edge.last.height + ROBOT.body_height, 0.0, 0.0])
    for u in (1.0, 0.75, 0.5):
        mid = pose + u * (goal - pose)
        if check_poses(mid[None], feet, np.ones(6, bool), edge).ok[0]:
            out.append(BodyMove(mid))
            break
    return out


def _replace_all(pose, feet, edge: Edge, out: list) -> None:
    """Each foot to its neutral point under `pose`, rear legs first, where the other five
    hold the body (feet updated)."""
    five = np.ones(6, bool)
    for leg in (2, 5, 1, 4, 0, 3):
        tgt = to_c(_NEUTRAL[leg][None], pose)[0]
        tgt[2] = float(edge.ground(tgt[:2])) + _R
        if (
            np.linalg.norm(tgt[:2] - feet[leg, :2]) < STEP_MIN / 2
            or abs(tgt[2] - feet[leg, 2]) > 1e-3
        ):
            continue
        five[:] = True
        five[leg] = False
        path = swing_path(feet[leg], tgt, edge)
        if (
            swing_reachable(path, pose[None], leg)[0]
            and check_poses(pose[None], feet, five, edge).ok[0]
        ):
            out.append(Swing(leg, path))
            feet[leg] = tgt


def approach(pose, feet_c, edge: Edge) -> tuple[list, np.ndarray, np.ndarray]:
    """Actions that bring the robot to the same start before every edge: the feet at their
    neutral points, the front ones APPROACH behind the edge, the body level at its height.
    Returns (actions, the pose, the feet after them)."""
    pose, feet = np.asarray(pose, float).copy(), np.asarray(feet_c, float).copy()
    out: list = []
    _replace_all(pose, feet, edge, out)
    front = float(np.mean(_NEUTRAL[[0, 3], 0]))
    # the edge the front feet face (a fresh climb's model may have edges behind them)
    lines, bases = edge.lines(), edge.bases()
    k = min(int(edge.tread(feet[[0, 3], :2]).max()), len(lines) - 1)
    gap = APPROACH_UP if lines[k].height > bases[k] else APPROACH_DOWN
    goal = np.array([lines[k].x - gap - front, bases[k] + ROBOT.body_height, 0.0, 0.0])
    goal[0] = float(np.clip(goal[0], pose[0] - APPROACH_MAX, pose[0] + APPROACH_MAX))
    if check_poses(goal[None], feet, np.ones(6, bool), edge).ok[0]:
        out.append(BodyMove(goal))
        pose = goal
        _replace_all(pose, feet, edge, out)
    return out, pose, feet
