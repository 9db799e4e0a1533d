"""The kinematics sweep's PNG: six panels drawn with OpenCV (imported only here)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ragno.robot import kinematics as kin
from ragno.robot import stability as stab
from ragno.robot.geometry import LEG_NAMES, ROBOT, TRIPODS, neutral_stance
from ragno.robot.sweep import LIFT, Sweep

_CANVAS = (900, 1300)  # px, height x width
_BLACK, _GREY = (0, 0, 0), (170, 170, 170)
_DARK = (40, 40, 40)
_GREEN = (60, 170, 60)
_RED = (0, 0, 220)
_REASON_BGR = {  # ok, dead zone, beyond reach, too close, joint limits
    0: (120, 200, 90),
    1: (60, 60, 200),
    2: (245, 245, 245),
    3: (200, 120, 60),
    4: (150, 220, 250),
}
_REASON_LEGEND = (
    ("reachable", 0),
    ("r<d dead zone", 1),
    ("beyond reach", 2),
    ("too close", 3),
    ("joint limits", 4),
)
_CURVE_BGR = [
    _DARK,
    (200, 80, 30),
    (30, 120, 220),
    (60, 170, 60),
    (160, 60, 160),
    (0, 160, 200),
    (120, 120, 0),
    (90, 90, 220),
    (200, 160, 60),
]
_ROBOT_VIEW = (-0.25, 0.25)  # m, both axes of the robot's top view
_REACH_RINGS = (0.025, 0.05)  # m, reference circles of the stride reach panel
_PLOT_PAD = 0.005  # m above and below the curves of the margin and clearance panels
_BOLD_CURVES = 3  # the first margin curves (all six, the tripods) drawn thicker


def _put(img, text: str, org, scale: float, color=_BLACK, thick: int = 1) -> None:
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, thick, cv2.LINE_AA)


class _Panel:
    """Data -> pixel mapping of one plot panel on the canvas."""

    def __init__(self, img, rect, xlim, ylim, title, equal=False):
        x0, y0, w, h = rect
        self.img, self.x0, self.y0, self.w, self.h = img, x0, y0, w, h
        if equal:  # same m/px on both axes
            sx = w / (xlim[1] - xlim[0])
            sy = h / (ylim[1] - ylim[0])
            s = min(sx, sy)
            cx, cy = np.mean(xlim), np.mean(ylim)
            xlim = (cx - w / s / 2, cx + w / s / 2)
            ylim = (cy - h / s / 2, cy + h / s / 2)
        self.xlim, self.ylim = xlim, ylim
        _put(img, title, (x0, y0 - 10), 0.5)

    def px(self, x, y):
        u = self.x0 + (np.asarray(x) - self.xlim[0]) / (self.xlim[1] - self.xlim[0]) * self.w
        v = self.y0 + (self.ylim[1] - np.asarray(y)) / (self.ylim[1] - self.ylim[0]) * self.h
        return np.stack([u, v], -1)

    def frame(self, xlabel, ylabel, nticks=5):
        img, x0, y0, w, h = self.img, self.x0, self.y0, self.w, self.h
        cv2.rectangle(img, (x0, y0), (x0 + w, y0 + h), _BLACK, 1)
        for t in np.linspace(*self.xlim, nticks):
            u = int(self.px(t, self.ylim[0])[0])
            cv2.line(img, (u, y0 + h), (u, y0 + h + 4), _BLACK, 1)
            _put(img, f"{t:.2f}", (u - 16, y0 + h + 16), 0.35)
        for t in np.linspace(*self.ylim, nticks):
            v = int(self.px(self.xlim[0], t)[1])
            cv2.line(img, (x0 - 4, v), (x0, v), _BLACK, 1)
            _put(img, f"{t:.2f}", (x0 - 40, v + 4), 0.35)
        _put(img, xlabel, (x0 + w // 2 - 30, y0 + h + 32), 0.4)
        _put(img, ylabel, (x0 - 58, y0 - 10), 0.4)

    def polyline(self, x, y, color, thick=1, closed=False):
        p = self.px(x, y)
        good = np.all(np.isfinite(p), -1)
        if good.sum() >= 2:
            pts = np.round(p[good]).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(self.img, [pts], closed, color, thick, cv2.LINE_AA)

    def dot(self, x, y, color, r=3):
        u, v = np.round(self.px(x, y)).astype(int)
        cv2.circle(self.img, (int(u), int(v)), r, color, -1, cv2.LINE_AA)

    def text(self, x, y, s, color=_BLACK, scale=0.4):
        u, v = np.round(self.px(x, y)).astype(int)
        _put(self.img, s, (int(u), int(v)), scale, color)

    def image(self, reason_map):
        """Colour map of IK reasons on the full panel (rows = y ascending)."""
        lut = np.array([_REASON_BGR[k] for k in range(5)], dtype=np.uint8)
        rgb = lut[reason_map[::-1]]
        self.img[self.y0 : self.y0 + self.h, self.x0 : self.x0 + self.w] = cv2.resize(
            rgb, (self.w, self.h), interpolation=cv2.INTER_NEAREST
        )


def _side_view(img, s: Sweep) -> None:
    """(a) one right leg's reach in its base x-z plane, with the standing leg drawn in."""
    g = s.workspace.grid
    lim = (float(g[0]), float(g[-1]))
    a = _Panel(img, (70, 70, 340, 340), lim, lim, "(a) right leg, base x-z at y=-d: reach")
    a.image(s.workspace.side_reason)
    a.frame("x [m]", "z")
    a.dot(ROBOT.stand.reach, -ROBOT.stand.foot_drop, _BLACK, 4)
    q = kin.standing_joints()[9:12]  # rf, a right leg
    chain = kin.mdh_transforms(q, "right", cumulative=True)[:, :3, 3]
    a.polyline(np.r_[0, chain[:, 0]], np.r_[0, chain[:, 2]], _DARK, 2)


def _top_view(img, s: Sweep) -> None:
    """(b) one right leg's reach at the standing height, and the legend of the reach maps."""
    g = s.workspace.grid
    lim = (float(g[0]), float(g[-1]))
    title = f"(b) right leg, base x-y at z=-{ROBOT.stand.foot_drop:.3f}"
    b = _Panel(img, (480, 70, 340, 340), lim, lim, title)
    b.image(s.workspace.top_reason)
    b.frame("x [m]", "y")
    b.dot(ROBOT.stand.reach, -kin.D, _BLACK, 4)
    for k, (name, code) in enumerate(_REASON_LEGEND):
        y = 90 + 18 * k
        cv2.rectangle(img, (840, y - 10), (852, y + 2), _REASON_BGR[code], -1)
        cv2.rectangle(img, (840, y - 10), (852, y + 2), _BLACK, 1)
        _put(img, name, (858, y), 0.4)


def _robot_view(img, s: Sweep) -> None:
    """(c) the robot from above: body, standing legs, tripod support polygons, CoM and the
    stride reach around each foot."""
    st = neutral_stance()
    title = "(c) top view: stance, tripods, stride reach"
    c = _Panel(img, (960, 70, 320, 340), _ROBOT_VIEW, _ROBOT_VIEW, title, equal=True)
    c.frame("x [m] (forward)", "y")
    bx, by = ROBOT.body_size[0] / 2, ROBOT.body_size[1] / 2
    c.polyline([bx, -bx, -bx, bx], [by, by, -by, -by], _GREY, 2, closed=True)
    pts = stab.leg_points(kin.standing_joints())
    for i in range(6):
        c.polyline(pts[i, :, 0], pts[i, :, 1], _DARK, 2)
        c.text(st[i, 0] + 0.01, st[i, 1], LEG_NAMES[i])
    for k, tri in enumerate(TRIPODS):
        hull = stab.support_polygon(st[list(tri)])
        c.polyline(hull[:, 0], hull[:, 1], _CURVE_BGR[1 + k], 1, closed=True)
    unit = np.stack([np.cos(s.directions), np.sin(s.directions)], -1)
    for i in range(6):
        ring = st[i, :2] + s.reach[:, None] * unit
        c.polyline(ring[:, 0], ring[:, 1], _GREEN, 1, closed=True)
    com = stab.center_of_mass(kin.standing_joints())
    c.dot(com[0], com[1], _RED, 4)
    c.text(-0.24, -0.23, "green: stride reach of all 6 feet; red dot: CoM", scale=0.35)


def _stride_reach(img, s: Sweep) -> None:
    """(d) the stride reach against direction, feet on the ground and lifted."""
    rmax = float(max(s.reach.max(), s.reach_lifted.max(), 0.01)) * 1.15
    lim = (-rmax, rmax)
    title = "(d) stride reach vs direction (body frame)"
    d = _Panel(img, (70, 500, 340, 340), lim, lim, title, equal=True)
    d.frame("dx [m]", "dy")
    t = np.linspace(0, 2 * np.pi, 100)
    for rr in _REACH_RINGS:
        d.polyline(rr * np.cos(t), rr * np.sin(t), _GREY, 1, closed=True)
    c, sn = np.cos(s.directions), np.sin(s.directions)
    d.polyline(s.reach * c, s.reach * sn, _CURVE_BGR[2], 2, closed=True)
    d.polyline(s.reach_lifted * c, s.reach_lifted * sn, _CURVE_BGR[1], 1, closed=True)
    legend = f"orange: feet on ground, blue: lifted {LIFT:g} m"
    d.text(-rmax * 0.95, rmax * 0.88, legend, scale=0.35)
    d.text(_REACH_RINGS[-1], 0.002, f"{_REACH_RINGS[-1]:g}", _GREY, 0.35)


def _margins(img, s: Sweep) -> None:
    """(e) the static margin of each support set against the feet shift, with its legend."""
    vals = np.concatenate([v[np.isfinite(v)] for v in s.margins.values()])
    ylim = (min(float(vals.min()), 0.0) - _PLOT_PAD, float(vals.max()) + _PLOT_PAD)
    xlim = (float(s.shifts[0]), float(s.shifts[-1]))
    title = "(e) static margin of support sets vs feet shift along x"
    e = _Panel(img, (480, 500, 400, 340), xlim, ylim, title)
    e.frame("feet shift in body x [m]", "margin [m]")
    e.polyline(s.shifts[[0, -1]], [0, 0], _GREY, 1)
    for k, (name, margin) in enumerate(s.margins.items()):
        col = _CURVE_BGR[k % len(_CURVE_BGR)]
        e.polyline(s.shifts, margin, col, 2 if k < _BOLD_CURVES else 1)
        _put(img, name, (905, 520 + 16 * k), 0.4, col)


def _clearance(img, s: Sweep) -> None:
    """(f) the clearance of each adjacent leg pair while the tripods are out of phase."""
    cmin = float(np.nanmin(s.clearance))
    cmax = float(np.nanmax(s.clearance))
    xlim = (float(s.shifts[0]), float(s.shifts[-1]))
    ylim = (min(cmin, 0.0) - _PLOT_PAD, cmax + _PLOT_PAD)
    title = "(f) adjacent-leg clearance, tripods out of phase"
    f = _Panel(img, (945, 700, 335, 140), xlim, ylim, title)
    f.frame("tripod A shift (B opposite) [m]", "m", nticks=3)
    for k in range(s.clearance.shape[1]):
        col = _CURVE_BGR[(k + 1) % len(_CURVE_BGR)]
        f.polyline(s.shifts, s.clearance[:, k], col, 1)
        f.text(xlim[0] + 0.003 + 0.03 * k, cmax, stab.ADJACENT_PAIR_NAMES[k], col, 0.33)


def plot(path: Path, s: Sweep) -> None:
    """Draw the sweep's six panels and write them to `path` as a PNG."""
    img = np.full((*_CANVAS, 3), 255, np.uint8)
    _put(img, "Ragno kinematics sweep (ragno kin sweep)", (20, 28), 0.7, thick=2)
    for panel in (_side_view, _top_view, _robot_view, _stride_reach, _margins, _clearance):
        panel(img, s)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")
