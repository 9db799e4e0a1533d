"""Odometry drift against ground truth: paths with turns walked on the stack, every estimate
compared with truth/pose (`ragno bench odometry`, tests/test_odometry_drift.py).

A case is a path (square, figure eight, slalom: timelines of velocity commands, ~5 m)
on a ground (flat, or a mildly rough heightfield). It runs with the vision profile (the
camera, the vision service's visual odometry and fusion) and a recorder; from the MCAP
file come the three estimates side by side:
  legs       the stance feet alone (ragno.gait.Odometry without the gyro, replayed on the
             recorded joints, switches and gait phases, as the gait computes it);
  legs_gyro  state/odometry as the gait published it (the feet, yaw from the gyro);
  fused      state/pose as the vision service published it (legs + gyro + camera).
Each estimate and the truth are taken relative to their own first pose. The drift is the
position error at the end over the distance walked (truth, summed at 10 Hz); the
largest error along the way and the final heading error go beside it.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ragno.msgs.stamps import stamp_s

SPEED = 0.15  # m/s forward
TURN = 0.5  # rad/s in place
START_S = 0.5  # standing before the first command (the gait learns the gyro's bias)
DISTANCE_SAMPLE_S = 0.1
STAMP_MATCH_MS = 11  # the gait phase this close to a joint state belongs to its tick

GROUNDS = {
    "flat": "{kind: flat}",
    "rough": "{kind: rough, amplitude: 0.015, seed: 11, scale: 0.1, extent: 8.0, "
    "clear_radius: 0.25}",
}


def _square() -> list[tuple[float, float, float]]:
    """Four 1.25 m sides, turning 90 deg in place between them: (duration, vx, wz)."""
    side, turn = 1.25 / SPEED, (math.pi / 2) / TURN
    return [(side, SPEED, 0.0), (turn, 0.0, TURN)] * 3 + [(side, SPEED, 0.0)]


def _figure_eight() -> list[tuple[float, float, float]]:
    """A left circle then a right one, walking and turning at once (2.5 m each)."""
    wz = 2 * math.pi * SPEED / 2.5
    t = 2.5 / SPEED
    return [(t, SPEED, wz), (t, SPEED, -wz)]


def _slalom() -> list[tuple[float, float, float]]:
    """Forward with the turn swapping sides every 3 s (5 m)."""
    legs = int(round(5.0 / SPEED / 3.0))
    return [(3.0, SPEED, 0.6 * (1 if k % 2 else -1)) for k in range(legs)]


PATHS = {"square": _square, "figure8": _figure_eight, "slalom": _slalom}


def scenario_text(path: str, ground: str, gait: str = "tripod") -> str:
    """The case as a scenario file (docs/scenarios.md)."""
    t, lines = START_S, []
    for duration, vx, wz in PATHS[path]():
        lines.append(f"  - {{t: {t:.3f}, velocity: {{vx: {vx:.4f}, wz: {wz:.4f}}}}}")
        t += duration
    lines.append(f"  - {{t: {t:.3f}, velocity: {{vx: 0.0, wz: 0.0}}}}")
    return (
        f"name: drift-{path}-{ground}\n"
        f"description: odometry drift, {path} on {ground} ground\n"
        f"terrain: {GROUNDS[ground]}\n"
        f"gait: {{type: {gait}}}\n"
        "timeline:\n" + "\n".join(lines) + f"\nduration: {t + 1.0:.3f}\n"
    )


@dataclass
class Tracks:
    """What a run recorded: (n, 4) arrays of (t, x, y, yaw)."""

    truth: np.ndarray
    legs: np.ndarray
    legs_gyro: np.ndarray
    fused: np.ndarray


def read_tracks(mcap: str | Path) -> Tracks:
    """The truth, the replayed legs-only odometry and the two published estimates."""
    from ragno.gait import Odometry
    from ragno.record.mcap_io import McapScan
    from ragno.robot import kinematics

    truth, odom, fused = [], [], []
    joints, contacts, stance = {}, {}, {}
    for m in McapScan(mcap).messages():
        key = m.topic.split("/", 2)[-1]
        if key not in ("truth/pose", "state/odometry", "state/pose") and key not in (
            "state/joints",
            "state/contacts",
            "gait/phase",
        ):
            continue
        msg = m.decode()
        t = stamp_s(msg)
        k = int(round(t * 1000))
        if key == "truth/pose":
            truth.append((t, msg.x, msg.y, msg.yaw))
        elif key == "state/odometry":
            odom.append((t, msg.x, msg.y, msg.yaw))
        elif key == "state/pose":
            fused.append((t, msg.x, msg.y, msg.yaw))
        elif key == "state/joints":
            joints[k] = np.asarray(msg.position)
        elif key == "state/contacts":
            contacts[k] = np.asarray(msg.contact, dtype=bool)
        else:
            stance[k] = np.array([not leg.swing for leg in msg.legs])
    legs, o, last = [], Odometry(), None
    phase_ms = np.array(sorted(stance))
    for k in sorted(set(joints) & set(contacts)):
        if not len(phase_ms):
            break
        near = phase_ms[np.argmin(np.abs(phase_ms - k))]
        if abs(near - k) > STAMP_MATCH_MS:
            continue
        t = k / 1000
        dt = 0.02 if last is None else t - last
        last = t
        o.update(dt, kinematics.feet_body(joints[k]), stance[near] & contacts[k], (0.0, 0.0, 0.0))
        legs.append((t, o.x, o.y, o.yaw))
    arr = [np.array(a, dtype=float).reshape(-1, 4) for a in (truth, legs, odom, fused)]
    return Tracks(*arr)


def _relative(track: np.ndarray) -> np.ndarray:
    """The track in the frame of its first pose."""
    x0, y0, yaw0 = track[0, 1:]
    c, s = math.cos(yaw0), math.sin(yaw0)
    dx, dy = track[:, 1] - x0, track[:, 2] - y0
    out = track.copy()
    out[:, 1], out[:, 2] = c * dx + s * dy, -s * dx + c * dy
    out[:, 3] = (track[:, 3] - yaw0 + math.pi) % (2 * math.pi) - math.pi
    return out


def drift(truth: np.ndarray, est: np.ndarray) -> dict:
    """End and largest position error (m, and % of the distance walked), end heading error."""
    if len(est) < 2:
        return {"samples": int(len(est))}
    # Truth at the estimate's stamps, interpolated: in real time the gait stamps its
    # outputs with the joint state's stamp extrapolated, not on the sim's tick grid.
    keep = (est[:, 0] >= truth[0, 0]) & (est[:, 0] <= truth[-1, 0])
    es = est[keep]
    yaw = np.unwrap(truth[:, 3])
    tr = np.stack(
        [es[:, 0]] + [np.interp(es[:, 0], truth[:, 0], c) for c in (truth[:, 1], truth[:, 2], yaw)],
        axis=1,
    )
    if len(es) < 2:
        return {"samples": int(len(es))}
    tr, es = _relative(tr), _relative(es)
    step = max(1, int(round(DISTANCE_SAMPLE_S / max(np.median(np.diff(tr[:, 0])), 1e-3))))
    walked = float(np.sum(np.hypot(np.diff(tr[::step, 1]), np.diff(tr[::step, 2]))))
    err = np.hypot(es[:, 1] - tr[:, 1], es[:, 2] - tr[:, 2])
    yaw = (es[:, 3] - tr[:, 3] + math.pi) % (2 * math.pi) - math.pi
    return {
        "samples": int(len(es)),
        "distance_m": round(walked, 3),
        "end_error_m": round(float(err[-1]), 4),
        "end_error_pct": round(100 * float(err[-1]) / max(walked, 1e-9), 2),
        "max_error_m": round(float(err.max()), 4),
        "max_error_pct": round(100 * float(err.max()) / max(walked, 1e-9), 2),
        "end_yaw_error_deg": round(math.degrees(float(yaw[-1])), 2),
    }


def run_case(path: str, ground: str, realtime: bool = False, log=None, workdir=None) -> dict:
    """Walk one case on the stack and compare legs, legs+gyro and fused with truth."""
    from ragno.experiment.runner import run_scenario
    from ragno.scenario import load_scenario

    with tempfile.TemporaryDirectory(prefix="ragno-drift-", dir=workdir) as tmp:
        sc_path = Path(tmp) / f"drift-{path}-{ground}.yaml"
        sc_path.write_text(scenario_text(path, ground))
        mcap = Path(tmp) / "run.mcap"
        rec = ["ragno", "record", "--out", str(mcap), "--no-derived", "--keys", RECORDED_KEYS]
        m = run_scenario(
            load_scenario(sc_path),
            lockstep=not realtime,
            profiles=["vision"],
            log=log,
            extra_services={"recorder": rec},
        )
        tracks = read_tracks(mcap)
    return {
        "path": path,
        "ground": ground,
        "mode": "realtime" if realtime else "lockstep",
        "rtf": m["rtf"],
        "fell": m["fell"],
        "legs": drift(tracks.truth, tracks.legs),
        "legs_gyro": drift(tracks.truth, tracks.legs_gyro),
        "fused": drift(tracks.truth, tracks.fused),
    }


RECORDED_KEYS = ",".join(
    ["truth/pose", "state/odometry", "state/pose", "state/joints", "state/contacts", "gait/phase"]
)
