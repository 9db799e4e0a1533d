"""The climb plan re-anchored on what the robot senses: its height on known ground, its yaw.

The climb plan (`ragno.gait.stepplan`) moves the body and places the feet open loop in the
climb frame C. Measured on MuJoCo (0.08 m step, lockstep), the servos follow their
commands within 1-3 mm, yet the plan drifts from the robot:

* in height: every landing is taken at the height its switch closed at, read through the
  plan's pose; the body's error at that moment goes into the foot, and from the feet into
  the body's next poses. The body ended 12 mm lower than the plan had it by the rear
  crossings and 20 mm by the end (the feet on the top read 10-12 mm above the top found,
  the body's underside nearer the edge than planned);
* in yaw: the body turned for a rear leg (`climbturn`) gets ~70 % of each turn (its feet
  slip), 13 degrees of a planned 20; the rear foot's crossing then came down in front of
  the face, 27 mm short of where the plan had it.

So between actions the plan is re-anchored: the body's height and pitch on the feet
standing (switch closed) on ground whose height is known (the lower ground, a top a foot
has found), each one's measured point (the pots' FK) through the plan's pose against its
tread (a line along x; one foot on a corner left out); the body's yaw on the gyro, integrated
since the climb began less the bias the heading learnt before it. The feet move with the
body (re-expressed in C under the corrected pose, where the joints hold them), so the
command does not change at that instant: what changes is where
the plan believes the robot stands, and so its next step. A slide along the path is not
seen this way (the pots see nothing of the whole robot sliding): a crossing foot that
finds no top still goes back and moves the edge (`ClimbSequence._no_top`).
"""

from __future__ import annotations

import numpy as np

from ragno.gait import stepplan as sp
from ragno.gait.edges import Edge
from ragno.robot.geometry import ROBOT

STILL_MIN = 100  # gyro readings with the body held still before their median is the bias
HEIGHT_MIN = 0.0005  # m: a height error smaller than this is left (the readings' noise)
YAW_MIN = np.radians(0.2)  # rad: a yaw error smaller than this is left
# a larger error at one re-anchoring is not the plan's drift (1-3 mm an action) but the
# model's: a foot on a tread it is not on (an edge misplaced), on a corner; left alone
HEIGHT_MAX, PITCH_ERR_MAX = 0.01, np.radians(3.0)
PITCH_MIN = np.radians(0.2)  # rad: a pitch error smaller than this is left
PITCH_SPAN = 0.12  # m along x the feet on known ground span to tell the body's pitch
OUTLIER = 0.008  # m: a foot this far off the others' line is not on its tread as modelled


class ClimbYaw:
    """The body's yaw since the climb began: the gyro's readings summed, less a bias. The
    bias is the median of the readings taken while the plan holds the body still (a swing,
    a search): the slips of a leg lifting are brief, and the heading's bias learnt on the
    walk up to the edge (its prior until STILL_MIN readings came) was 25 % off after 9 s
    (0.0037 rad/s for the sim's 0.005: 7 degrees over a 100 s climb)."""

    def __init__(self, bias: float):
        self.prior = bias
        self.sum = 0.0  # rad: the readings times their spans
        self.span = 0.0  # s they cover
        self.still: list[float] = []  # readings with the body held still, rad/s

    def add(self, rate: float, span: float, still: bool) -> None:
        self.sum += rate * span
        self.span += span
        if still and span > 0:
            self.still.append(rate)

    def bias(self) -> float:
        if len(self.still) < STILL_MIN:
            return self.prior
        return float(np.median(self.still))

    def yaw(self) -> float:
        return self.sum - self.bias() * self.span


def known_ground(edge: Edge, xy) -> tuple[np.ndarray, np.ndarray]:
    """(heights, known) of the treads under points (..., 2): the lower ground is known,
    a tread past an edge once a foot has measured it."""
    k = edge.tread(xy)
    found = np.array([True] + [e.found for e in edge.lines()])
    return edge.ground(xy), found[k]


def posture_error(pose, feet_c, meas_b, standing, edge: Edge) -> tuple[float, float] | None:
    """(m the body is above where the plan has it, rad it is pitched nose up more) from the
    standing feet on known ground: their measured points (body frame) through `pose`
    against their treads, a line fitted along x (only the height when they span less than
    PITCH_SPAN, or are fewer than three); feet more than OUTLIER off the fit are left out
    once (a foot on a corner). None when no such foot (or no reading)."""
    if meas_b is None:
        return None
    g, known = known_ground(edge, np.asarray(feet_c)[:, :2])
    use = np.asarray(standing, bool) & known
    if not use.any():
        return None
    m = sp.to_c(np.asarray(meas_b, float), pose)
    dx, up = m[:, 0] - pose[0], g + ROBOT.foot_radius - m[:, 2]  # each foot's way onto its ground
    for _ in range(2):
        if use.sum() >= 3 and np.ptp(dx[use]) >= PITCH_SPAN:
            slope, dz = np.polyfit(dx[use], up[use], 1)
        else:
            slope, dz = 0.0, float(np.median(up[use]))
        off = np.abs(up - (dz + slope * dx)) > OUTLIER
        if not (off & use).any() or (use & ~off).sum() < 1:
            break
        use = use & ~off
    if abs(dz) > HEIGHT_MAX or abs(np.arctan(slope)) > PITCH_ERR_MAX:
        return None
    # a foot dx ahead of the body goes up by dx * pitch when the body pitches nose up
    return float(dz), float(np.arctan(slope))


def anchored(pose, feet_c, err, yaw: float | None):
    """(pose, feet) with the body moved by err = (dz, pitch) (the feet with it) and turned
    to the measured yaw (the feet where the joints hold them under it); None is left."""
    pose, feet = np.array(pose, float), np.array(feet_c, float)
    body = sp.to_body(feet, pose)
    new = pose.copy()
    if err is not None:
        dz, dp = err
        if abs(dz) >= HEIGHT_MIN:
            new[1] += dz
        if abs(dp) >= PITCH_MIN:
            new[2] += dp
    if yaw is not None and abs(yaw - pose[3]) >= YAW_MIN:
        new[3] = yaw
    if np.array_equal(new, pose):
        return pose, feet
    return new, sp.to_c(body, new)
