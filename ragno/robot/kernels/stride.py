"""The stride limiter's kernels: the candidates' cycle feet and the whole candidate scan.

A point carried by a twist (`trajectory.carry`), the twist-dependent part of
`ragno.gait.stride.cycle_feet` (the stance feet carried, the swing blend, the lifted z),
and `StrideLimiter.evaluate` whole (`_scan`: the candidates' cycle feet, stride, IK, joint
speeds, clearance, CoM and support margin, candidate by candidate, its attitude-free
figures kept between calls in a memo)."""

from __future__ import annotations

import math

import numpy as np

from ragno.robot.kernels.jit import _c, _jit
from ragno.robot.kernels.legs import _ik_foot, _pose_figures
from ragno.robot.kernels.margins import _margin_pose, _tolerances


@_jit
def _carry_xy(nx, ny, vx, vy, wz, ta):  # pragma: no cover - compiled
    """trajectory.carry of the point (nx, ny) by the twist (vx, vy, wz) over ta: (x, y)."""
    th = wz * ta
    sn, cs = math.sin(th), math.cos(th)
    if abs(th) < 1e-9:
        dx, dy = vx * ta, vy * ta
    else:
        dx, dy = (sn * vx - (1 - cs) * vy) / wz, ((1 - cs) * vx + sn * vy) / wz
    x, y = nx - dx, ny - dy
    return cs * x + sn * y, -sn * x + cs * y


@_jit
def _cycle_feet(n, tw, tau, stance, ease, zextra, stance_z, b, c, t_st):  # pragma: no cover
    """stride.cycle_feet's twist-dependent part, in its operations and order: n (6, 3) the
    neutral points, tw (S, 3) the twists, tau (K, 6) each sample's stance time (0 in
    swing), stance (K, 6), ease (K, 6) the swing's ground progress, zextra (K, 6) the
    lift (0 in stance). (feet (S, K, 6, 3), aep (S, 6, 3), pep (S, 6, 3))."""
    ns, kn = tw.shape[0], tau.shape[0]
    feet = np.empty((ns, kn, 6, 3))
    aep = np.empty((ns, 6, 3))
    pep = np.empty((ns, 6, 3))
    for j in range(ns):
        vx, vy, wz = tw[j, 0], tw[j, 1], tw[j, 2]
        for i in range(6):  # carried by -t_st / 2 (touchdown), +t_st / 2 (liftoff)
            aep[j, i, 0], aep[j, i, 1] = _carry_xy(n[i, 0], n[i, 1], vx, vy, wz, -0.5 * t_st)
            pep[j, i, 0], pep[j, i, 1] = _carry_xy(n[i, 0], n[i, 1], vx, vy, wz, 0.5 * t_st)
            aep[j, i, 2] = pep[j, i, 2] = n[i, 2]
        for k in range(kn):
            for i in range(6):
                if stance[k, i]:
                    fx, fy = _carry_xy(n[i, 0], n[i, 1], vx, vy, wz, tau[k, i])
                else:
                    px, py = pep[j, i, 0], pep[j, i, 1]
                    fx = px + (aep[j, i, 0] - px) * ease[k, i]
                    fy = py + (aep[j, i, 1] - py) * ease[k, i]
                feet[j, k, i, 0], feet[j, k, i, 1] = fx, fy
                feet[j, k, i, 2] = ((stance_z + b * fx) + c * fy) + zextra[k, i]
    return feet, aep, pep


@_jit
def _scan(
    cyc, tw, stride_max, rot_lb, dt, lims, first, explain, es, ik, lc, memo
):  # pragma: no cover - compiled
    """stride.StrideLimiter.evaluate of candidate twists tw (S, 3): each candidate's cycle
    feet, stride, IK, joint speeds, leg clearance, CoM and support margin, the numpy
    path's operations in its order (the attitude and base products as the plain sums of
    kinematics.rotate and to_leg_bases). cyc: `_cycle_feet`'s inputs but the twists (n,
    tau, stance, ease, zextra, (stance_z, b, c, t_st)); lims (min clearance, joint speed
    max, min margin); es the elbow's sign, ik: kinematics.ik_consts(); lc:
    stability.leg_consts(). With `first`, only what `StrideLimiter.limit` reads: the
    candidates in order up to the first feasible one, each checked up to its first
    failure (stride, reach, joint speed, clearance, margin; reach and joint speed sample
    by sample, so one too fast early stops before its reach is all known) and, with `explain`, the
    first one up to what names its reason and the last one whole; figures left out stay
    at their defaults (reach False, clearance inf, margin -inf). Returns (feasible (S,),
    reach (S, K, 6), feet (S, K, 6, 3), stride (S, 6), stride_ok (S,), clearance (S, K,
    4), speed (S, 18), margin (S, K)). memo: what does not depend on the attitude, kept
    between calls on the same twists and body-frame cycle (`scan_memo`): the cycle's feet,
    the IK and the clearance and CoM of the samples done so far (read, else computed and
    kept), so a call that differs only in rot_lb does the margins alone."""
    n, tau, stance, ease, zextra, zbc = cyc
    ns, kn = tw.shape[0], tau.shape[0]
    made, feet, aep, pep, q_m, code_m, ik_n, clear_m, com_m, fig_n = memo
    if not made[0]:
        f_new, a_new, p_new = _cycle_feet(
            n, tw, tau, stance, ease, zextra, zbc[0], zbc[1], zbc[2], zbc[3]
        )
        feet[:] = f_new
        aep[:] = a_new
        pep[:] = p_new
        made[0] = True
    min_clear, speed_most, min_margin = lims
    rot, tr, side, lens, com_links, mass, pairs, rad, mc, total = lc
    stride = np.empty((ns, 6))
    stride_ok = np.empty(ns, np.bool_)
    for j in range(ns):
        top = -math.inf
        for i in range(6):
            dx, dy = aep[j, i, 0] - pep[j, i, 0], aep[j, i, 1] - pep[j, i, 1]
            stride[j, i] = math.sqrt(dx * dx + dy * dy)
            top = max(top, stride[j, i])
        stride_ok[j] = top <= stride_max + 1e-9
    # the level-frame feet (xy), and polygon_margin's tolerances from the largest stance
    # coordinate of every candidate (as the numpy path's batch has it)
    fl = np.empty((ns, kn, 6, 2))
    f_max = 0.0
    for j in range(ns):
        for k in range(kn):
            for i in range(6):
                x, y, z = feet[j, k, i, 0], feet[j, k, i, 1], feet[j, k, i, 2]
                fl[j, k, i, 0] = (x * rot_lb[0, 0] + y * rot_lb[0, 1]) + z * rot_lb[0, 2]
                fl[j, k, i, 1] = (x * rot_lb[1, 0] + y * rot_lb[1, 1]) + z * rot_lb[1, 2]
                if stance[k, i]:
                    f_max = max(f_max, abs(fl[j, k, i, 0]), abs(fl[j, k, i, 1]))
    thr, tol = _tolerances(f_max)
    reach = np.zeros((ns, kn, 6), np.bool_)
    clear = np.full((ns, kn, 4), math.inf)
    speed = np.zeros((ns, 18))
    margin = np.full((ns, kn), -math.inf)
    feasible = np.zeros(ns, np.bool_)
    q = np.empty((kn, 6, 3))
    pts = np.empty((6, 4, 3))
    com = np.empty((kn, 3))
    idx = np.empty(6, np.int64)
    edges = np.empty((36, 6))
    for j in range(ns):
        # with `first`: the first candidate's figures up to its reason's (`limit` names
        # it), the last's all (its margin is reported when none is feasible), the others'
        # up to their first failing check
        last = not first or (explain and j == ns - 1)
        j0 = explain and j == 0
        if first and j > 0 and not stride_ok[j]:
            continue
        # a candidate of which `limit` reads only whether it is feasible stops at the
        # first pair of samples whose joint speed is too high: its IK need not go on
        brief = first and not (last or j0)
        ok, too_fast = True, False
        for k in range(kn):
            if k >= ik_n[j]:  # not in the memo yet
                for i in range(6):
                    a1, a2, a3, code_m[j, k, i] = _ik_foot(feet[j, k, i], i, es, True, ik)
                    q_m[j, k, i, 0], q_m[j, k, i, 1], q_m[j, k, i, 2] = a1, a2, a3
                ik_n[j] = k + 1
            for i in range(6):
                for a in range(3):
                    q[k, i, a] = q_m[j, k, i, a]
                reach[j, k, i] = code_m[j, k, i] == 0
                ok = ok and code_m[j, k, i] == 0
            if not ok and first:  # the reason names the first point out of reach
                break
            if brief and k > 0:
                for i in range(6):
                    for a in range(3):
                        too_fast = too_fast or abs(q[k, i, a] - q[k - 1, i, a]) / dt > speed_most
                if too_fast:
                    break
        if too_fast or not (ok and stride_ok[j]):
            continue
        fast = 0.0
        for i in range(6):
            for a in range(3):
                top = 0.0
                for k in range(kn):
                    v = abs(q[(k + 1) % kn, i, a] - q[k, i, a]) / dt
                    top = max(top, v)
                speed[j, 3 * i + a] = top
                fast = max(fast, top)
        good = fast <= speed_most
        if not (good or last or j0):
            continue
        for k in range(kn):
            if k >= fig_n[j]:  # not in the memo yet
                _pose_figures(
                    q[k], rot, tr, side, lens, com_links, mass, pairs, rad, mc, total, pts,
                    clear_m[j, k], com_m[j, k],
                )  # fmt: skip
                fig_n[j] = k + 1
            clear[j, k, :] = clear_m[j, k, :]
            com[k, :] = com_m[j, k, :]
            for m in range(4):
                good = good and clear[j, k, m] >= min_clear
            if not (good or last or j0):
                break
        if not (good or last):
            continue
        for k in range(kn):
            x, y, z = com[k, 0], com[k, 1], com[k, 2]
            cx = (x * rot_lb[0, 0] + y * rot_lb[0, 1]) + z * rot_lb[0, 2]
            cy = (x * rot_lb[1, 0] + y * rot_lb[1, 1]) + z * rot_lb[1, 2]
            margin[j, k] = _margin_pose(cx, cy, fl[j, k], stance[k], thr, tol, idx, edges)
            good = good and margin[j, k] >= min_margin
            if not (good or last or j0):
                break
        feasible[j] = good
        if first and good:
            break
    return feasible, reach, feet, stride, stride_ok, clear, speed, margin


def cycle_feet(n, tw, tau, stance, ease, zextra, stance_z, b, c, t_st):
    """`_cycle_feet` (arrays made contiguous, the figures floats)."""
    return _cycle_feet(
        *(_c(a) for a in (n, tw, tau)),
        _c(stance, np.bool_),
        *(_c(a) for a in (ease, zextra)),
        *(float(v) for v in (stance_z, b, c, t_st)),
    )


def scan(cyc: tuple, tw, stride_max, rot_lb, dt, lims, first, explain, es, ik, lc, memo) -> tuple:
    """`_scan`, in the one compiled signature `first_call_s` loads: cyc (n (6, 3), tau,
    stance (bool), ease, zextra (K, 6), zbc (4,)) contiguous and writeable, rot_lb (3, 3);
    memo from `scan_memo` for these twists and this cycle (filled in by the call)."""
    lims = tuple(float(v) for v in lims)
    tw, rot_lb, stride_max, dt = _c(tw), _c(rot_lb), float(stride_max), float(dt)
    first, explain = bool(first), bool(explain)
    return _scan(cyc, tw, stride_max, rot_lb, dt, lims, first, explain, es, ik, lc, memo)


def scan_memo(ns: int, kn: int, reuse: tuple | None = None) -> tuple:
    """An empty memo for `scan` of ns twists over kn samples: `reuse`'s arrays emptied (a
    memo dropped, of that shape: nothing of it is read once its counts are 0), else new."""
    if reuse is not None and reuse[1].shape[:2] == (ns, kn):
        made, ik_n, fig_n = reuse[0], reuse[6], reuse[9]
        made[0] = False
        ik_n[:] = 0
        fig_n[:] = 0
        return reuse
    return (
        np.zeros(1, np.bool_),  # the feet made
        np.empty((ns, kn, 6, 3)),  # the cycle's feet, touchdown and liftoff points
        np.empty((ns, 6, 3)),
        np.empty((ns, 6, 3)),
        np.empty((ns, kn, 6, 3)),  # the IK of the samples [0, ik_n) of each twist
        np.empty((ns, kn, 6), np.int64),
        np.zeros(ns, np.int64),
        np.empty((ns, kn, 4)),  # the clearance and CoM of the samples [0, fig_n)
        np.empty((ns, kn, 3)),
        np.zeros(ns, np.int64),
    )
