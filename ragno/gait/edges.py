"""The ground a climb plans on: straight edges across its path, one after another (stairs).

In the climb frame C (`ragno.gait.stepplan`): the lower ground at height 0 under the body
when the climb began, x along its path. `Edge` is the first edge (the one a front foot
found) and, in `more`, the edges found past it, nearest first, all parallel (one normal
n): the ground is 0 before the first line, then each line's `height` (absolute, in C)
up to the next line. One edge (`more` empty) is the old model.

What a landing says about the ground (`learn`): each swing comes down onto its switch,
and the height it closed at is compared with the tread its foot is over. A tread whose
height no foot has measured yet takes the first foot's (or, level with the tread before,
its edge is further on); on a measured tread a landing within TREAD_TOL of it is the
readings' noise (the body's sag and pitch error put the measured foot 10-20 mm off);
one at the height of the tread before or after moves the edge between; one higher than
the last tread is on a further step (a new edge just behind the foot). A front foot
stopped on its way over the last tread has met the face of a further step
(`ClimbSequence`, `found_ahead`).

The edges a climb crossed outlive it (`Passed`): carried with the body while the gait walks
on, a fresh climb that starts with feet near them (stairs whose treads are longer than one
climb reaches: it ends "over" short of the next edge) takes them into its model (`inherit`),
instead of counting the ground under its feet as one flat tread; the feet standing on the
tread before one of them move it (`learn`), as the model may be off by the slides.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ragno.gait.trajectory import carry
from ragno.robot.geometry import ROBOT

# m: a landing this near a measured tread's height is on it (the readings' noise is ~10 mm;
# the rises climbed are 0.03 m and more)
TREAD_TOL = 0.02
LEVEL = 0.01  # m: a landing this near the tread before an unmeasured one is on that tread
MOVE_NEAR = 0.06  # m: a landing this near past an edge, level with below, moves it
AGAIN = 0.01  # m a further step is guessed higher than the last one
_R = ROBOT.foot_radius
KEEP_BEHIND = 0.10  # m behind the rearmost foot a passed edge still matters to a climb
PASSED_RANGE = 0.6  # m: a passed edge further than this from the body is forgotten


@dataclass
class Edge:
    """A straight edge (the ground `height` past n·xy = x) and the edges past it (`more`)."""

    x: float
    height: float
    n: tuple[float, float] = (1.0, 0.0)
    more: list[Edge] = field(default_factory=list)
    found: bool = False  # the height past the line measured by a foot

    def dist(self, xy) -> np.ndarray:
        """Signed distance of points (..., 2) past this (the first) edge line."""
        xy = np.asarray(xy, dtype=float)
        return xy[..., 0] * self.n[0] + xy[..., 1] * self.n[1] - self.x

    def ground(self, xy) -> np.ndarray:
        """The ground's height at points (..., 2): every edge's tread."""
        g = np.where(self.dist(xy) >= 0.0, self.height, 0.0)
        for e in self.more:
            g = np.where(e.dist(xy) >= 0.0, e.height, g)
        return g

    def lines(self) -> list[Edge]:
        """Every edge line, nearest first (each as a single edge: its own x and height)."""
        return [self, *self.more]

    def bases(self) -> list[float]:
        """The height before each line (the tread it rises or drops from)."""
        return [0.0] + [e.height for e in self.lines()[:-1]]

    @property
    def last(self) -> Edge:
        return self.more[-1] if self.more else self

    def tread(self, xy) -> np.ndarray:
        """Which tread points (..., 2) are on: 0 before the first line, k past the k-th."""
        return sum((e.dist(xy) >= 0.0).astype(int) for e in self.lines())

    def ahead(self, xy) -> np.ndarray:
        """Signed distance of points past the nearest line ahead of each (< 0), or past
        the last line (>= 0) for points past every line."""
        lines = self.lines()
        d = lines[-1].dist(xy)
        for e in reversed(lines[:-1]):
            de = e.dist(xy)
            d = np.where(de < 0.0, de, d)
        return d

    def crossed(self, a, b) -> list[tuple[Edge, float]]:
        """The lines (with the height before each) a straight move from a to b crosses."""
        return [
            (e, base)
            for e, base in zip(self.lines(), self.bases(), strict=True)
            if np.sign(e.dist(a)) != np.sign(e.dist(b))
        ]

    def add(self, x: float, height: float, found: bool) -> Edge:
        """A further edge past the last one (a step of a staircase)."""
        e = Edge(float(x), float(height), self.n, found=found)
        self.more.append(e)
        return e


def learn(edge: Edge, p, leg: str, leads: bool = True) -> str:
    """What foot `leg` landing at p = (x, y, the ground's height where its switch closed)
    says about the ground: the model moved (`edge`), and what was learnt ('' nothing).
    Only a leading (front) foot finds a further step: the feet behind land where the front
    ones have been, and a rear foot, far from the body's centre, reads its height off by
    the body's pitch error (20 mm and more)."""
    lines, bases = edge.lines(), edge.bases()
    k = int(edge.tread(np.asarray(p[:2], dtype=float)))
    g, x = float(p[2]), float(p[0])
    if k >= 1 and not lines[k - 1].found:
        e = lines[k - 1]
        if abs(g - bases[k - 1]) < LEVEL:  # level with the tread before: the edge is further on
            e.x = x + 2 * _R
            return f"{leg}: the edge is further on"
        e.height, e.found = g, True
        return f"{leg} found the top at {1000 * g:.0f} mm"
    here = bases[k] if k < len(lines) else lines[-1].height
    if abs(g - here) <= TREAD_TOL:
        return ""  # its tread, as measured: the readings' noise
    if g < here:
        if k == 0 or float(lines[k - 1].dist(p[:2])) > MOVE_NEAR:
            return ""  # far past it: the readings' error (a drop ahead is the gait's)
        lines[k - 1].x = x + 2 * _R  # on the tread before: that edge is further on
        return f"{leg}: the edge is further on"
    if k == len(lines):
        if not leads:
            return ""
        edge.add(x - 2 * _R, g, found=True)
        return f"{leg} found a further step at {1000 * g:.0f} mm"
    nxt = lines[k]  # higher than its tread: on the next one, whose edge is nearer
    if nxt.found and g < 0.5 * (here + nxt.height):
        return ""  # nearer its own tread than the next: the body's error, not the edge's
    nxt.x = x - 2 * _R
    if not nxt.found:
        nxt.height, nxt.found = g, True
    return f"{leg}: the edge is nearer"


def found_ahead(edge: Edge, foot_x: float, most: float) -> Edge:
    """A foot over the last tread stopped at foot_x (its centre) on its way: the face of a
    further step. Its height until a foot finds it: the last step's rise and AGAIN more (a
    staircase's steps are alike; a step higher stops the crossing foot again), at most
    `most` over that tread."""
    lines, bases = edge.lines(), edge.bases()
    rise = (
        max(abs(e.height - b) for e, b in zip(lines, bases, strict=True) if e.found)
        if any(e.found for e in lines)
        else most
    )
    return edge.add(foot_x + _R, edge.last.height + min(most, rise + AGAIN), found=False)


@dataclass
class Passed:
    """The edges a finished climb crossed, in the body frame: two points on each line
    (`pts`, (m, 2, 3)) and the height of the ground past each (`heights`, (m,)) and before
    the first (`base`), relative to the tread past the last."""

    pts: np.ndarray
    heights: np.ndarray
    base: float

    @classmethod
    def of(cls, edge: Edge, to_body) -> Passed:
        """A climb's edges, its C frame's points put into the body frame by `to_body`."""
        lines = edge.lines()
        top = lines[-1].height
        c = np.array([[(e.x, -0.1, top), (e.x, 0.1, top)] for e in lines])
        pts = np.asarray(to_body(c.reshape(-1, 3)), float).reshape(len(lines), 2, 3)
        heights = np.array([e.height - top for e in lines])
        return cls(pts, heights, -top)

    def carry(self, twist, dt: float) -> None:
        """The body moved by twist for dt (the lines are fixed on the ground)."""
        if np.any(twist):
            self.pts = carry(self.pts.reshape(-1, 3), twist, dt).reshape(self.pts.shape)

    def far(self) -> bool:
        """Every line further than PASSED_RANGE from the body: nothing to keep."""
        mid = 0.5 * (self.pts[:, 0, :2] + self.pts[:, 1, :2])
        return bool((np.hypot(mid[:, 0], mid[:, 1]) > PASSED_RANGE).all())

    def lines_c(self, to_c) -> list[tuple[float, float, float]]:
        """(x where each line crosses the C frame's x axis, the height before it and past
        it, relative to the last tread), nearest first; `to_c` puts body-frame points
        into C."""
        out = []
        before = [self.base, *self.heights[:-1].tolist()]
        for k, h in enumerate(self.heights.tolist()):
            a, b = np.asarray(to_c(self.pts[k]), float)[:, :2]
            if abs(b[1] - a[1]) < 1e-6:
                continue  # along the body's path: not an edge across it
            x = a[0] + (b[0] - a[0]) * (0.0 - a[1]) / (b[1] - a[1])
            out.append((float(x), float(before[k]), float(h)))
        return sorted(out)


def as_far_as_the_feet(edge: Edge, xy) -> list[str]:
    """Each line put as far on as the feet on the ground past it (xy, (k, 2)) let it be:
    just behind the rearmost of them. A passed edge carried with the body is further on
    than its model when the robot slid back (it does, pushing up a step, and the pots do
    not see it): a foot then put just past the model's line is really short of it, and
    comes down on no ground; one put behind a line that is further back lands early, on
    its switch, and tells it (`learn`). Returns what moved."""
    xy = np.asarray(xy, float)
    said = []
    for e in edge.lines():
        d = e.dist(xy)
        past = d >= 0.0
        if past.any() and float(d[past].min()) > 2e-3:
            step = float(d[past].min()) - 1e-3
            e.x += step
            said.append(f"an edge behind put {1000 * step:.0f} mm on, at the feet past it")
    return said


def inherit(passed: Passed, to_c, feet_c, ground, new_x: float) -> Edge | None:
    """The staircase model a fresh climb starts from: the passed edges the feet are near
    (not more than KEEP_BEHIND behind the rearmost foot on the ground, and short of the new
    edge at new_x), the ground before the first of them at height 0. None if there are
    none. The new edge is not in it yet (`found_ahead` puts it in)."""
    feet_c = np.asarray(feet_c, float)
    rear = float(feet_c[np.asarray(ground, bool), 0].min())
    kept = [ln for ln in passed.lines_c(to_c) if rear - KEEP_BEHIND < ln[0] < new_x - 2 * _R]
    if not kept:
        return None
    zero = kept[0][1]
    e = Edge(kept[0][0], kept[0][2] - zero, found=True)
    for x, _, h in kept[1:]:
        e.add(x, h - zero, found=True)
    return e
