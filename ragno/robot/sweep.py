"""The kinematics sweep: leg workspace, stride and yaw reach, margins and leg clearance."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ragno.robot import kinematics as kin
from ragno.robot import stability as stab
from ragno.robot.geometry import LEG_NAMES, ROBOT, TRIPODS, WAVE_ORDER, neutral_stance

DEFAULT_OUT = "runs/kin-sweep"
DEFAULT_RES = 241  # grid points per axis of the 2-D reach maps
MIN_RES = 41  # coarser maps no longer show the dead zone
VOLUME_GRID = 72  # points per axis of the 3-D grid the reachable volume is counted on
GRID_MARGIN = 0.01  # m the reach maps extend past the leg's longest reach
DIRECTION_STEP_DEG = 5.0  # between the directions the stride reach is found along
STRIDE_MAX = 0.15  # m: farthest feet translation tried
STRIDE_STEP = 0.001  # m
LIFT = 0.03  # m: the feet raised, for the stride reach of lifted feet
YAW_MAX_DEG = 60.0  # farthest body yaw tried
YAW_STEP_DEG = 0.25
SHIFT_MAX = 0.06  # m: feet shift along x either way for margins and clearance
SHIFT_POINTS = 49
REPORT_STRIDE = 0.05  # m: the stride the worst margin and clearance are reported over
_M3_TO_L = 1e3


@dataclass
class Workspace:
    """Reachability of a right leg: IK reason maps of the side and top views on `grid`,
    and the reachable volume with and without the joint limits."""

    grid: np.ndarray
    side_reason: np.ndarray  # base x-z at y = -d; rows are z, columns x
    top_reason: np.ndarray  # base x-y at the stance height; rows are y, columns x
    volume_l: float
    volume_geom_l: float


@dataclass
class Sweep:
    """Everything the sweep computed: the summary and the plot are both made from it."""

    workspace: Workspace
    directions: np.ndarray  # rad, the stride reach directions (body frame)
    reach: np.ndarray  # m, stride reach along each direction, feet on the ground
    reach_lifted: np.ndarray  # m, the same with the feet raised by LIFT
    yaw: float  # rad, body yaw reach with the feet fixed
    shifts: np.ndarray  # m, feet shifts along body x
    margins: dict[str, np.ndarray]  # support set -> margin at each shift (nan: no IK)
    clearance: np.ndarray  # (shifts, adjacent pairs) clearance of the tripods out of phase


def workspace(res: int) -> Workspace:
    """Reach maps of a right leg: side view (base x-z at y = -d), top view at the stance
    height, and the reachable volume from a 3-D grid."""
    ext = kin.L1 + kin.REACH_MAX + GRID_MARGIN
    g = np.linspace(-ext, ext, res)
    xx, zz = np.meshgrid(g, g)
    side_pts = np.stack([xx, np.full_like(xx, -kin.D), zz], -1)
    _, _, why_side = kin.leg_ik_batch(side_pts, "right")
    xx, yy = np.meshgrid(g, g)
    top_pts = np.stack([xx, yy, np.full_like(xx, -ROBOT.stand.foot_drop)], -1)
    _, _, why_top = kin.leg_ik_batch(top_pts, "right")
    g3 = np.linspace(-ext, ext, VOLUME_GRID)
    cell = (g3[1] - g3[0]) ** 3
    p3 = np.stack(np.meshgrid(g3, g3, g3, indexing="ij"), -1)
    _, ok3, _ = kin.leg_ik_batch(p3, "right")
    _, ok3_geo, _ = kin.leg_ik_batch(p3, "right", check_limits=False)
    return Workspace(
        grid=g,
        side_reason=why_side,
        top_reason=why_top,
        volume_l=float(ok3.sum() * cell * _M3_TO_L),
        volume_geom_l=float(ok3_geo.sum() * cell * _M3_TO_L),
    )


def stride_reach(directions: np.ndarray, lift: float = 0.0) -> np.ndarray:
    """Largest body-frame translation of all six stance feet along each direction that every
    leg can still follow (IK inside the joint limits), m."""
    st = neutral_stance()
    dist = np.arange(0.0, STRIDE_MAX + STRIDE_STEP, STRIDE_STEP)
    dv = np.stack([np.cos(directions), np.sin(directions), np.zeros_like(directions)], -1)
    feet = st + dv[:, None, None, :] * dist[None, :, None, None] + np.array([0, 0, lift])
    _, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
    good = ok.all(-1)  # (ndir, ndist)
    first_bad = np.where(good.all(-1), len(dist), np.argmin(good, axis=-1))
    return dist[np.maximum(first_bad - 1, 0)]


def yaw_reach() -> float:
    """Largest body yaw either way, rad, that every leg follows with its foot fixed."""
    st = neutral_stance()
    out = []
    for sgn in (1.0, -1.0):
        ang = np.radians(np.arange(0.0, YAW_MAX_DEG, YAW_STEP_DEG)) * sgn
        c, s = np.cos(ang), np.sin(ang)
        rot = np.zeros(ang.shape + (3, 3))
        rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1
        feet = np.einsum("aij,kj->aki", rot, st)
        _, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
        good = ok.all(-1)
        k = len(ang) if good.all() else int(np.argmin(good))
        out.append(abs(float(ang[max(k - 1, 0)])))
    return min(out)


def support_sets() -> dict[str, tuple[int, ...]]:
    """The support sets of the gaits, by name: all six feet, each tripod, each wave phase."""
    sets = {
        "all six": tuple(range(6)),
        "tripod A (lf rm lr)": TRIPODS[0],
        "tripod B (lm rf rr)": TRIPODS[1],
    }
    for leg in WAVE_ORDER:
        sets[f"wave, {LEG_NAMES[leg]} up"] = tuple(j for j in range(6) if j != leg)
    return sets


def margins_over_stride(shifts: np.ndarray) -> dict[str, np.ndarray]:
    """Stability margin of each support set while its feet sweep the stride: body-frame
    feet shifted by s along x (the body at a different point of the stance phase)."""
    st = neutral_stance()
    bp = kin.standing_body_pose()
    feet = st[None] + np.array([1.0, 0, 0]) * shifts[:, None, None]
    q, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
    out = {}
    for name, legs in support_sets().items():
        contact = np.zeros(6, bool)
        contact[list(legs)] = True
        m = stab.stability_margin(bp, q, contact)
        out[name] = np.where(ok[:, contact].all(-1), m, np.nan)
    return out


def tripod_clearance(shifts: np.ndarray) -> np.ndarray:
    """Adjacent-leg clearance while the two tripods are out of phase (A at +s, B at -s)."""
    st = neutral_stance()
    feet = np.repeat(st[None], len(shifts), 0)
    for leg in TRIPODS[0]:
        feet[:, leg, 0] += shifts
    for leg in TRIPODS[1]:
        feet[:, leg, 0] -= shifts
    q, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
    clr = stab.adjacent_leg_clearance(q)
    return np.where(ok.all(-1)[:, None], clr, np.nan)


def sweep(res: int = DEFAULT_RES) -> Sweep:
    """Run every part of the sweep; `res` grid points per axis of the reach maps."""
    dirs = np.radians(np.arange(0.0, 360.0, DIRECTION_STEP_DEG))
    shifts = np.linspace(-SHIFT_MAX, SHIFT_MAX, SHIFT_POINTS)
    return Sweep(
        workspace=workspace(max(MIN_RES, res)),
        directions=dirs,
        reach=stride_reach(dirs),
        reach_lifted=stride_reach(dirs, lift=LIFT),
        yaw=yaw_reach(),
        shifts=shifts,
        margins=margins_over_stride(shifts),
        clearance=tripod_clearance(shifts),
    )


def summary(s: Sweep) -> dict:
    """The sweep's figures (what summary.json holds)."""
    q_stand = kin.standing_joints()
    n_dirs, mid = len(s.directions), len(s.shifts) // 2
    in_stride = np.abs(s.shifts) <= REPORT_STRIDE + 1e-12
    return {
        "total_mass_kg": ROBOT.total_mass,
        "body_height_m": ROBOT.body_height,
        "stand_joints_deg": [round(float(v), 2) for v in np.degrees(q_stand[:3])],
        "stand_pulses_us": [round(float(v), 1) for v in kin.angles_to_pulses_us(q_stand)[:3]],
        "leg_workspace_l": round(s.workspace.volume_l, 3),
        "leg_workspace_no_limits_l": round(s.workspace.volume_geom_l, 3),
        "stride_reach_m": {
            "forward": float(s.reach[0]),
            "backward": float(s.reach[n_dirs // 2]),
            "left": float(s.reach[n_dirs // 4]),
            "right": float(s.reach[3 * n_dirs // 4]),
            "min_any_direction": float(s.reach.min()),
            f"min_any_direction_lifted_{LIFT:g}": float(s.reach_lifted.min()),
        },
        "yaw_reach_deg": round(math.degrees(s.yaw), 2),
        "stance_margin_m": {k: round(float(v[mid]), 4) for k, v in s.margins.items()},
        f"min_margin_over_stride_{REPORT_STRIDE:g}_m": {
            k: round(float(np.nanmin(v[in_stride])), 4) for k, v in s.margins.items()
        },
        f"min_adjacent_clearance_tripod_{REPORT_STRIDE:g}_m": round(
            float(np.nanmin(s.clearance[in_stride])), 4
        ),
    }


def write_sweep(out_dir: str | Path = DEFAULT_OUT, res: int = DEFAULT_RES) -> dict:
    """Sweep, write kin-sweep.png and summary.json into `out_dir`; the summary with the
    PNG's path and the seconds taken."""
    from ragno.robot.sweep_plot import plot

    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    s = sweep(res)
    figures = summary(s)
    png = out_dir / "kin-sweep.png"
    plot(png, s)
    (out_dir / "summary.json").write_text(json.dumps(figures, indent=2) + "\n")
    figures["png"] = str(png)
    figures["seconds"] = round(time.perf_counter() - t0, 2)
    return figures


def table(s: dict) -> str:
    """A `write_sweep` summary as a readable table."""
    rows = [
        ("total mass", f"{s['total_mass_kg']:.3f} kg"),
        ("standing body height", f"{s['body_height_m']:.3f} m"),
        ("standing joints q1 q2 q3", " ".join(f"{v:+.1f}" for v in s["stand_joints_deg"]) + " deg"),
        ("standing servo pulses", " ".join(f"{v:.0f}" for v in s["stand_pulses_us"]) + " us"),
        ("leg workspace (in limits)", f"{s['leg_workspace_l']:.3f} l"),
        ("leg workspace (geometry only)", f"{s['leg_workspace_no_limits_l']:.3f} l"),
    ]
    for k, v in s["stride_reach_m"].items():
        rows.append((f"stride reach, {k.replace('_', ' ')}", f"{v:.3f} m"))
    rows.append(("body yaw reach (feet fixed)", f"+-{s['yaw_reach_deg']:.1f} deg"))
    stride = f"{REPORT_STRIDE:g}"
    for k, v in s["stance_margin_m"].items():
        worst = s[f"min_margin_over_stride_{stride}_m"][k]
        rows.append((f"margin {k}", f"{v:+.4f} m (worst over +-{stride} m stride {worst:+.4f})"))
    clearance = s[f"min_adjacent_clearance_tripod_{stride}_m"]
    rows.append(("adjacent-leg clearance, tripod", f"{clearance:.4f} m"))
    w = max(len(r[0]) for r in rows)
    rule = "-" * (w + 40)
    lines = ["Ragno kinematics sweep", rule, *(f"{k:<{w}}  {v}" for k, v in rows), rule]
    lines.append(f"plot: {s['png']}  ({s['seconds']:.2f} s)")
    return "\n".join(lines)
