"""`ragno kin`: leg FK/IK from the command line and the workspace/stability sweep (a PNG)."""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from ragno.robot import kinematics as kin
from ragno.robot import sweep
from ragno.robot.geometry import LEG_NAMES, SIDES, leg_base_transform, leg_index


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
        "--out", default=sweep.DEFAULT_OUT, help="output directory (default %(default)s)"
    )
    sw.add_argument(
        "--res", type=int, default=sweep.DEFAULT_RES, help="grid points per axis of the 2-D maps"
    )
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
def _sweep(args) -> int:
    figures = sweep.write_sweep(args.out, args.res)
    print(json.dumps(figures) if args.json else sweep.table(figures))
    return 0
