"""Batch leg-IK throughput: vectorised kinematics.leg_ik_batch vs a per-point math loop."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout

from ragno.robot import kinematics as kin  # noqa: E402


def ik_point(x: float, y: float, z: float, s: float) -> tuple[float, float, float] | None:
    """The same equations (paper 1, 2a-b, 3, elbow up) for one point with the math module:
    eq (1)'s hip-yaw branch, then the other one (the foot behind the yaw axis)."""
    d = kin.D
    r2 = x * x + y * y
    if r2 < d * d:
        return None
    e = math.sqrt(r2 - d * d)
    return _branch(x, y, z, e, s) or _branch(x, y, z, -e, s)


def _branch(x: float, y: float, z: float, rho: float, s: float):
    l1, l2, l3, d = kin.L1, kin.L2, kin.L3, kin.D
    q1 = math.atan2(y, x) + math.atan2(d, rho)
    u = rho - l1
    c3 = (u * u + z * z - l2 * l2 - l3 * l3) / (2 * l2 * l3)
    if c3 > 1 or c3 < -1:
        return None
    q3 = math.atan2(-math.sqrt(1 - c3 * c3), c3)
    q2 = s * math.atan2(z, u) + math.atan2(l3 * math.sin(-q3), l3 * math.cos(q3) + l2)
    q1 = (q1 + math.pi) % (2 * math.pi) - math.pi
    q2 = (q2 + math.pi) % (2 * math.pi) - math.pi
    lim = kin.JOINT_LIMITS
    for q, (lo, hi) in zip((q1, q2, q3), lim, strict=True):
        if not lo <= q <= hi:
            return None
    return q1, q2, q3


def workload(n: int, seed: int = 0) -> np.ndarray:
    """n foot points around the standing point (mostly reachable, some not)."""
    rng = np.random.default_rng(seed)
    base = np.array([0.07, -kin.D, -0.065])
    return base + rng.uniform(-0.06, 0.06, size=(n, 3))


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_ik", description=__doc__)
    ap.add_argument("-n", type=int, default=100_000, help="points per batch (default %(default)s)")
    ap.add_argument(
        "--loop-n", type=int, default=None, help="points for the Python loop (default: same as -n)"
    )
    ap.add_argument("--repeat", type=int, default=5, help="best of N for the batch run")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    pts = workload(args.n)
    loop_n = args.loop_n or args.n
    lp = pts[:loop_n].tolist()

    q, ok, _ = kin.leg_ik_batch(pts, "right")  # warm up, and the answer to compare against
    t_batch = _best(lambda: kin.leg_ik_batch(pts, "right"), args.repeat)

    def loop():
        return [ik_point(x, y, z, 1.0) for x, y, z in lp]

    t_loop = _best(loop, 1 if loop_n >= 50_000 else 3)
    res = loop()
    # Same equations, same answers: a benchmark of different work would be meaningless.
    ok_loop = np.array([r is not None for r in res])
    agree = bool(np.array_equal(ok_loop, ok[:loop_n]))
    q_loop = np.array([r if r is not None else (np.nan,) * 3 for r in res])
    max_diff = float(np.nanmax(np.abs(q_loop - q[:loop_n]))) if ok_loop.any() else 0.0

    out = {
        "bench": "ik",
        "n": args.n,
        "loop_n": loop_n,
        "reachable_fraction": round(float(ok.mean()), 4),
        "batch_s": t_batch,
        "batch_solves_per_s": args.n / t_batch,
        "loop_s": t_loop,
        "loop_solves_per_s": loop_n / t_loop,
        "speedup": (args.n / t_batch) / (loop_n / t_loop),
        "results_agree": agree and max_diff < 1e-12,
        "max_abs_diff_rad": max_diff,
        "numpy": np.__version__,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"leg IK, {args.n} points ({out['reachable_fraction']:.1%} reachable)")
        print(
            f"  numpy batch : {out['batch_solves_per_s']:>14,.0f} solves/s  "
            f"({t_batch * 1e3:.2f} ms)"
        )
        print(
            f"  python loop : {out['loop_solves_per_s']:>14,.0f} solves/s  "
            f"({t_loop * 1e3:.1f} ms for {loop_n})"
        )
        print(f"  speedup     : {out['speedup']:>14.1f} x")
        print(f"  same answers: {out['results_agree']} (max |dq| {max_diff:.1e} rad)")
    return 0 if out["results_agree"] else 1


if __name__ == "__main__":
    sys.exit(main())
