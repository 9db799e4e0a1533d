"""`ragno kin`: leg FK/IK from the command line and a workspace/stability sweep with a PNG plot."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ragno.robot import kinematics as kin
from ragno.robot import stability as stab
from ragno.robot.geometry import (
    LEG_NAMES,
    ROBOT,
    SIDES,
    TRIPODS,
    WAVE_ORDER,
    leg_base_transform,
    leg_index,
    neutral_stance,
)


def register(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="kin_cmd", metavar="{fk,ik,sweep}")
    sub.required = True

    def leg_args(p: argparse.ArgumentParser) -> None:
        g = p.add_mutually_exclusive_group()
        g.add_argument("--leg", help=f"leg name or index ({' '.join(LEG_NAMES)}); default rf")
        g.add_argument("--side", choices=("left", "right"), help="a bare leg of that side")

    fk = sub.add_parser("fk", help="foot point from joint angles")
    leg_args(fk)
    fk.add_argument("q", nargs=3, type=float, metavar=("Q1", "Q2", "Q3"), help="joint angles")
    fk.add_argument("--deg", action="store_true", help="angles in degrees (default rad)")
    fk.add_argument("--json", action="store_true", help="one JSON object")

    ik = sub.add_parser("ik", help="joint angles from a foot point")
    leg_args(ik)
    ik.add_argument("p", nargs=3, type=float, metavar=("X", "Y", "Z"), help="foot point, m")
    ik.add_argument(
        "--frame",
        choices=("base", "body"),
        default="base",
        help="frame of the point: the leg base frame (default) or the body frame (needs --leg)",
    )
    ik.add_argument("--elbow", choices=("up", "down"), default="up")
    ik.add_argument("--json", action="store_true", help="one JSON object")

    sw = sub.add_parser("sweep", help="workspace, stride reach and stability sweep; writes a PNG")
    sw.add_argument(
        "--out", default="runs/kin-sweep", help="output directory (default %(default)s)"
    )
    sw.add_argument("--res", type=int, default=241, help="grid points per axis of the 2-D maps")
    sw.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def run(args: argparse.Namespace) -> int:
    try:
        return {"fk": _fk, "ik": _ik, "sweep": _sweep}[args.kin_cmd](args)
    except ValueError as exc:  # bad leg name, unreachable point: a message, not a traceback
        print(f"ragno kin {args.kin_cmd}: {exc}", file=sys.stderr)
        return 1


# ------------------------------------------------------------------------- fk / ik
def _leg_and_side(args) -> tuple[int | None, str]:
    if args.side:
        return None, args.side
    i = leg_index(args.leg if args.leg is not None else "rf")
    return i, SIDES[i]


def _fmt_q(q) -> str:
    return ", ".join(f"q{j + 1}={q[j]:+.5f} rad ({math.degrees(q[j]):+.2f} deg)" for j in range(3))


def _fk(args) -> int:
    i, side = _leg_and_side(args)
    q = np.radians(args.q) if args.deg else np.asarray(args.q, dtype=float)
    p = kin.leg_fk(q, side)
    out = {
        "side": side,
        "q": q.tolist(),
        "foot_base": p.tolist(),
        "within_limits": bool(kin.within_limits(q)),
    }
    if i is not None:
        t = leg_base_transform(i)
        out["leg"] = LEG_NAMES[i]
        out["foot_body"] = (t[:3, :3] @ p + t[:3, 3]).tolist()
    if args.json:
        print(json.dumps(out))
        return 0
    who = f"leg {out['leg']} ({side})" if i is not None else f"{side} leg"
    print(f"{who}: {_fmt_q(q)}")
    print("  foot, base frame: ({:+.5f}, {:+.5f}, {:+.5f}) m".format(*p))
    if i is not None:
        print("  foot, body frame: ({:+.5f}, {:+.5f}, {:+.5f}) m".format(*out["foot_body"]))
    if not out["within_limits"]:
        print("  warning: outside the joint limits", file=sys.stderr)
    return 0


def _ik(args) -> int:
    i, side = _leg_and_side(args)
    p = np.asarray(args.p, dtype=float)
    if args.frame == "body":
        if i is None:
            raise ValueError("--frame body needs --leg (the mount decides the base frame)")
        t = leg_base_transform(i)
        p = t[:3, :3].T @ (p - t[:3, 3])
    try:
        q = kin.leg_ik(p, side, elbow=args.elbow)
    except kin.UnreachableError as exc:
        if args.json:
            print(json.dumps({"ok": False, "reason": exc.reason, "error": str(exc)}))
        else:
            print(f"ragno kin ik: {exc}", file=sys.stderr)
        return 1
    pulses = kin.angle_to_pulse_us(q, np.arange(3))
    if args.json:
        print(
            json.dumps(
                {
                    "ok": True,
                    "side": side,
                    "q": q.tolist(),
                    "pulse_us": pulses.tolist(),
                    "foot_base": p.tolist(),
                }
            )
        )
        return 0
    who = f"leg {LEG_NAMES[i]} ({side})" if i is not None else f"{side} leg"
    print(f"{who}, elbow {args.elbow}: {_fmt_q(q)}")
    print("  servo pulses: " + ", ".join(f"{u:.1f} us" for u in pulses))
    return 0


# -------------------------------------------------------------------------- sweep
def _workspace(res: int):
    """Reachability maps of a right leg: side view (base x-z at y = -d), top view at the
    stance height, and the reachable volume from a 3-D grid."""
    ext = kin.L1 + kin.REACH_MAX + 0.01
    g = np.linspace(-ext, ext, res)
    xx, zz = np.meshgrid(g, g)
    side_pts = np.stack([xx, np.full_like(xx, -kin.D), zz], -1)
    _, ok_side, why_side = kin.leg_ik_batch(side_pts, "right")
    xx, yy = np.meshgrid(g, g)
    top_pts = np.stack([xx, yy, np.full_like(xx, -ROBOT.stand.foot_drop)], -1)
    _, ok_top, why_top = kin.leg_ik_batch(top_pts, "right")
    g3 = np.linspace(-ext, ext, 72)
    cell = (g3[1] - g3[0]) ** 3
    p3 = np.stack(np.meshgrid(g3, g3, g3, indexing="ij"), -1)
    _, ok3, _ = kin.leg_ik_batch(p3, "right")
    _, ok3_geo, _ = kin.leg_ik_batch(p3, "right", check_limits=False)
    return {
        "grid": g,
        "side_reason": why_side,
        "top_reason": why_top,
        "volume_l": float(ok3.sum() * cell * 1e3),
        "volume_geom_l": float(ok3_geo.sum() * cell * 1e3),
        "ok_side": ok_side,
    }


def _stride_reach(directions: np.ndarray, lift: float = 0.0, step: float = 0.001):
    """Largest body-frame translation of all six stance feet along each direction that every
    leg can still follow (IK inside the joint limits), m."""
    st = neutral_stance()
    dist = np.arange(0.0, 0.15 + step, step)
    dv = np.stack([np.cos(directions), np.sin(directions), np.zeros_like(directions)], -1)
    feet = st + dv[:, None, None, :] * dist[None, :, None, None] + np.array([0, 0, lift])
    _, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
    good = ok.all(-1)  # (ndir, ndist)
    first_bad = np.where(good.all(-1), len(dist), np.argmin(good, axis=-1))
    return dist[np.maximum(first_bad - 1, 0)]


def _yaw_reach(step_deg: float = 0.25):
    st = neutral_stance()
    out = []
    for sgn in (1.0, -1.0):
        ang = np.radians(np.arange(0.0, 60.0, step_deg)) * sgn
        c, s = np.cos(ang), np.sin(ang)
        rot = np.zeros(ang.shape + (3, 3))
        rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1
        feet = np.einsum("aij,kj->aki", rot, st)
        _, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
        good = ok.all(-1)
        k = len(ang) if good.all() else int(np.argmin(good))
        out.append(abs(float(ang[max(k - 1, 0)])))
    return min(out)


def _support_sets():
    sets = {
        "all six": tuple(range(6)),
        "tripod A (lf rm lr)": TRIPODS[0],
        "tripod B (lm rf rr)": TRIPODS[1],
    }
    for leg in WAVE_ORDER:
        sets[f"wave, {LEG_NAMES[leg]} up"] = tuple(j for j in range(6) if j != leg)
    return sets


def _margins_over_stride(shifts: np.ndarray):
    """Stability margin of each support set while its feet sweep the stride: body-frame
    feet shifted by s along x (the body at a different point of the stance phase)."""
    st = neutral_stance()
    bp = kin.standing_body_pose()
    feet = st[None] + np.array([1.0, 0, 0]) * shifts[:, None, None]
    q, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
    out = {}
    for name, legs in _support_sets().items():
        contact = np.zeros(6, bool)
        contact[list(legs)] = True
        m = stab.stability_margin(bp, q, contact)
        out[name] = np.where(ok[:, contact].all(-1), m, np.nan)
    return out


def _tripod_clearance(shifts: np.ndarray):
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


def _sweep(args) -> int:
    t0 = time.perf_counter()
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    ws = _workspace(max(41, args.res))
    dirs = np.radians(np.arange(0.0, 360.0, 5.0))
    reach0 = _stride_reach(dirs)
    reach_lift = _stride_reach(dirs, lift=0.03)
    yaw = _yaw_reach()
    shifts = np.linspace(-0.06, 0.06, 49)
    margins = _margins_over_stride(shifts)
    clearance = _tripod_clearance(shifts)
    q_stand = kin.standing_joints()
    stance_margins = {k: float(v[len(shifts) // 2]) for k, v in margins.items()}
    in50 = np.abs(shifts) <= 0.05 + 1e-12
    summary = {
        "total_mass_kg": ROBOT.total_mass,
        "body_height_m": ROBOT.body_height,
        "stand_joints_deg": [round(float(v), 2) for v in np.degrees(q_stand[:3])],
        "stand_pulses_us": [round(float(v), 1) for v in kin.angles_to_pulses_us(q_stand)[:3]],
        "leg_workspace_l": round(ws["volume_l"], 3),
        "leg_workspace_no_limits_l": round(ws["volume_geom_l"], 3),
        "stride_reach_m": {
            "forward": float(reach0[0]),
            "backward": float(reach0[len(dirs) // 2]),
            "left": float(reach0[len(dirs) // 4]),
            "right": float(reach0[3 * len(dirs) // 4]),
            "min_any_direction": float(reach0.min()),
            "min_any_direction_lifted_0.03": float(reach_lift.min()),
        },
        "yaw_reach_deg": round(math.degrees(yaw), 2),
        "stance_margin_m": {k: round(v, 4) for k, v in stance_margins.items()},
        "min_margin_over_stride_0.05_m": {
            k: round(float(np.nanmin(v[in50])), 4) for k, v in margins.items()
        },
        "min_adjacent_clearance_tripod_0.05_m": round(float(np.nanmin(clearance[in50])), 4),
    }
    png = out_dir / "kin-sweep.png"
    _plot(png, ws, dirs, reach0, reach_lift, shifts, margins, clearance)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    summary["png"] = str(png)
    summary["seconds"] = round(time.perf_counter() - t0, 2)
    if args.json:
        print(json.dumps(summary))
        return 0
    _print_table(summary)
    return 0


def _print_table(s: dict) -> None:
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
    for k, v in s["stance_margin_m"].items():
        worst = s["min_margin_over_stride_0.05_m"][k]
        rows.append((f"margin {k}", f"{v:+.4f} m (worst over +-0.05 m stride {worst:+.4f})"))
    rows.append(
        ("adjacent-leg clearance, tripod", f"{s['min_adjacent_clearance_tripod_0.05_m']:.4f} m")
    )
    w = max(len(r[0]) for r in rows)
    print("Ragno kinematics sweep")
    print("-" * (w + 40))
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
    print("-" * (w + 40))
    print(f"plot: {s['png']}  ({s['seconds']:.2f} s)")


# ---------------------------------------------------------------- PNG with OpenCV
_WHITE, _BLACK, _GREY = (255, 255, 255), (0, 0, 0), (170, 170, 170)
_REASON_BGR = {  # ok, dead zone, beyond reach, too close, joint limits
    0: (120, 200, 90),
    1: (60, 60, 200),
    2: (245, 245, 245),
    3: (200, 120, 60),
    4: (150, 220, 250),
}
_CURVE_BGR = [
    (40, 40, 40),
    (200, 80, 30),
    (30, 120, 220),
    (60, 170, 60),
    (160, 60, 160),
    (0, 160, 200),
    (120, 120, 0),
    (90, 90, 220),
    (200, 160, 60),
]


class _Panel:
    """Data -> pixel mapping of one plot panel on the canvas."""

    def __init__(self, img, x0, y0, w, h, xlim, ylim, title, equal=False):
        self.img, self.x0, self.y0, self.w, self.h = img, x0, y0, w, h
        if equal:  # same m/px on both axes
            sx = w / (xlim[1] - xlim[0])
            sy = h / (ylim[1] - ylim[0])
            s = min(sx, sy)
            cx, cy = np.mean(xlim), np.mean(ylim)
            xlim = (cx - w / s / 2, cx + w / s / 2)
            ylim = (cy - h / s / 2, cy + h / s / 2)
        self.xlim, self.ylim = xlim, ylim
        import cv2

        self.cv2 = cv2
        cv2.putText(
            img, title, (x0, y0 - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, _BLACK, 1, cv2.LINE_AA
        )

    def px(self, x, y):
        u = self.x0 + (np.asarray(x) - self.xlim[0]) / (self.xlim[1] - self.xlim[0]) * self.w
        v = self.y0 + (self.ylim[1] - np.asarray(y)) / (self.ylim[1] - self.ylim[0]) * self.h
        return np.stack([u, v], -1)

    def frame(self, xlabel, ylabel, nticks=5):
        cv2 = self.cv2
        cv2.rectangle(self.img, (self.x0, self.y0), (self.x0 + self.w, self.y0 + self.h), _BLACK, 1)
        for t in np.linspace(*self.xlim, nticks):
            u = int(self.px(t, self.ylim[0])[0])
            cv2.line(self.img, (u, self.y0 + self.h), (u, self.y0 + self.h + 4), _BLACK, 1)
            cv2.putText(
                self.img,
                f"{t:.2f}",
                (u - 16, self.y0 + self.h + 16),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.35,
                _BLACK,
                1,
                cv2.LINE_AA,
            )
        for t in np.linspace(*self.ylim, nticks):
            v = int(self.px(self.xlim[0], t)[1])
            cv2.line(self.img, (self.x0 - 4, v), (self.x0, v), _BLACK, 1)
            cv2.putText(
                self.img,
                f"{t:.2f}",
                (self.x0 - 40, v + 4),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.35,
                _BLACK,
                1,
                cv2.LINE_AA,
            )
        cv2.putText(
            self.img,
            xlabel,
            (self.x0 + self.w // 2 - 30, self.y0 + self.h + 32),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            _BLACK,
            1,
            cv2.LINE_AA,
        )
        cv2.putText(
            self.img,
            ylabel,
            (self.x0 - 58, self.y0 - 10),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            _BLACK,
            1,
            cv2.LINE_AA,
        )

    def polyline(self, x, y, color, thick=1, closed=False):
        p = self.px(x, y)
        good = np.all(np.isfinite(p), -1)
        if good.sum() >= 2:
            pts = np.round(p[good]).astype(np.int32).reshape(-1, 1, 2)
            self.cv2.polylines(self.img, [pts], closed, color, thick, self.cv2.LINE_AA)

    def dot(self, x, y, color, r=3):
        u, v = np.round(self.px(x, y)).astype(int)
        self.cv2.circle(self.img, (int(u), int(v)), r, color, -1, self.cv2.LINE_AA)

    def text(self, x, y, s, color=_BLACK, scale=0.4):
        u, v = np.round(self.px(x, y)).astype(int)
        self.cv2.putText(
            self.img,
            s,
            (int(u), int(v)),
            self.cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            color,
            1,
            self.cv2.LINE_AA,
        )

    def image(self, reason_map):
        """Colour map of IK reasons on the full panel (rows = y ascending)."""
        cv2 = self.cv2
        lut = np.array([_REASON_BGR[k] for k in range(5)], dtype=np.uint8)
        rgb = lut[reason_map[::-1]]
        self.img[self.y0 : self.y0 + self.h, self.x0 : self.x0 + self.w] = cv2.resize(
            rgb, (self.w, self.h), interpolation=cv2.INTER_NEAREST
        )


def _plot(path: Path, ws, dirs, reach0, reach_lift, shifts, margins, clearance) -> None:
    import cv2

    img = np.full((900, 1300, 3), 255, np.uint8)
    cv2.putText(
        img,
        "Ragno kinematics sweep (ragno kin sweep)",
        (20, 28),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.7,
        _BLACK,
        2,
        cv2.LINE_AA,
    )
    g = ws["grid"]
    lim = (float(g[0]), float(g[-1]))
    # (a) side view of one leg's reachable set
    a = _Panel(img, 70, 70, 340, 340, lim, lim, "(a) right leg, base x-z at y=-d: reach")
    a.image(ws["side_reason"])
    a.frame("x [m]", "z")
    stand = np.array([ROBOT.stand.reach, -ROBOT.stand.foot_drop])
    a.dot(*stand, _BLACK, 4)
    q = kin.standing_joints()[9:12]  # rf, a right leg
    chain = kin.mdh_transforms(q, "right", cumulative=True)[:, :3, 3]
    a.polyline(np.r_[0, chain[:, 0]], np.r_[0, chain[:, 2]], (40, 40, 40), 2)
    # (b) top view of one leg's reach at standing height
    b = _Panel(
        img,
        480,
        70,
        340,
        340,
        lim,
        lim,
        f"(b) right leg, base x-y at z=-{ROBOT.stand.foot_drop:.3f}",
    )
    b.image(ws["top_reason"])
    b.frame("x [m]", "y")
    b.dot(ROBOT.stand.reach, -kin.D, _BLACK, 4)
    legend = [
        ("reachable", 0),
        ("r<d dead zone", 1),
        ("beyond reach", 2),
        ("too close", 3),
        ("joint limits", 4),
    ]
    for k, (name, code) in enumerate(legend):
        y = 90 + 18 * k
        cv2.rectangle(img, (840, y - 10), (852, y + 2), _REASON_BGR[code], -1)
        cv2.rectangle(img, (840, y - 10), (852, y + 2), _BLACK, 1)
        cv2.putText(img, name, (858, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _BLACK, 1, cv2.LINE_AA)
    # (c) robot top view with stance, support tripods and stride reach per foot
    st = neutral_stance()
    c = _Panel(
        img,
        960,
        70,
        320,
        340,
        (-0.25, 0.25),
        (-0.25, 0.25),
        "(c) top view: stance, tripods, stride reach",
        equal=True,
    )
    c.frame("x [m] (forward)", "y")
    bx, by = ROBOT.body_size[0] / 2, ROBOT.body_size[1] / 2
    c.polyline([bx, -bx, -bx, bx], [by, by, -by, -by], _GREY, 2, closed=True)
    pts = stab.leg_points(kin.standing_joints())
    for i in range(6):
        c.polyline(pts[i, :, 0], pts[i, :, 1], (40, 40, 40), 2)
        c.text(st[i, 0] + 0.01, st[i, 1], LEG_NAMES[i])
    for k, tri in enumerate(TRIPODS):
        hull = stab.support_polygon(st[list(tri)])
        c.polyline(hull[:, 0], hull[:, 1], _CURVE_BGR[1 + k], 1, closed=True)
    for i in range(6):
        ring = st[i, :2] + reach0[:, None] * np.stack([np.cos(dirs), np.sin(dirs)], -1)
        c.polyline(ring[:, 0], ring[:, 1], (60, 170, 60), 1, closed=True)
    com = stab.center_of_mass(kin.standing_joints())
    c.dot(com[0], com[1], (0, 0, 220), 4)
    c.text(-0.24, -0.23, "green: stride reach of all 6 feet; red dot: CoM", scale=0.35)
    # (d) stride reach vs direction
    rmax = float(max(reach0.max(), reach_lift.max(), 0.01)) * 1.15
    d = _Panel(
        img,
        70,
        500,
        340,
        340,
        (-rmax, rmax),
        (-rmax, rmax),
        "(d) stride reach vs direction (body frame)",
        equal=True,
    )
    d.frame("dx [m]", "dy")
    for rr in (0.025, 0.05):
        t = np.linspace(0, 2 * np.pi, 100)
        d.polyline(rr * np.cos(t), rr * np.sin(t), _GREY, 1, closed=True)
    d.polyline(reach0 * np.cos(dirs), reach0 * np.sin(dirs), _CURVE_BGR[2], 2, closed=True)
    d.polyline(reach_lift * np.cos(dirs), reach_lift * np.sin(dirs), _CURVE_BGR[1], 1, closed=True)
    d.text(-rmax * 0.95, rmax * 0.88, "orange: feet on ground, blue: lifted 0.03 m", scale=0.35)
    d.text(0.05, 0.002, "0.05", _GREY, 0.35)
    # (e) stability margin over the stride
    vals = np.concatenate([v[np.isfinite(v)] for v in margins.values()])
    ylo, yhi = min(float(vals.min()), 0.0) - 0.005, float(vals.max()) + 0.005
    e = _Panel(
        img,
        480,
        500,
        400,
        340,
        (float(shifts[0]), float(shifts[-1])),
        (ylo, yhi),
        "(e) static margin of support sets vs feet shift along x",
    )
    e.frame("feet shift in body x [m]", "margin [m]")
    e.polyline(shifts[[0, -1]], [0, 0], _GREY, 1)
    names = list(margins)
    for k, name in enumerate(names):
        col = _CURVE_BGR[k % len(_CURVE_BGR)]
        e.polyline(shifts, margins[name], col, 2 if k < 3 else 1)
        cv2.putText(
            img, name, (905, 520 + 16 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.4, col, 1, cv2.LINE_AA
        )
    # (f) adjacent-leg clearance in a tripod gait
    cmin = float(np.nanmin(clearance))
    cmax = float(np.nanmax(clearance))
    f = _Panel(
        img,
        945,
        700,
        335,
        140,
        (float(shifts[0]), float(shifts[-1])),
        (min(cmin, 0.0) - 0.005, cmax + 0.005),
        "(f) adjacent-leg clearance, tripods out of phase",
    )
    f.frame("tripod A shift (B opposite) [m]", "m", nticks=3)
    from ragno.robot.stability import ADJACENT_PAIR_NAMES

    for k in range(clearance.shape[1]):
        f.polyline(shifts, clearance[:, k], _CURVE_BGR[(k + 1) % len(_CURVE_BGR)], 1)
        f.text(
            float(shifts[0]) + 0.003 + 0.03 * k,
            cmax,
            ADJACENT_PAIR_NAMES[k],
            _CURVE_BGR[(k + 1) % len(_CURVE_BGR)],
            0.33,
        )
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")
