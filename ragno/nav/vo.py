"""Visual odometry on the ground plane: floor features tracked between two camera frames.

The front camera looks down at a floor it knows the height of: corners in the lower part
of the image are tracked into the next frame (pyramidal Lucas-Kanade, checked backwards),
each pixel's ray is cut with the floor plane (camera mount from `ragno.robot.geometry`;
the body's height and tilt over the floor from the stance feet, `ground_from_feet`), and
a RANSAC rigid fit of the two point sets gives the body's planar motion between the
frames. Points that are not on the floor (an obstacle's face) do not move rigidly with
the ground and fall out as outliers. The fit's scatter gives the estimate's uncertainty
(`Increment.sigma_xy`), which the fusion weighs it by.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ragno.robot import kinematics
from ragno.robot.geometry import ROBOT
from ragno.robot.kinematics import rpy_matrix

# The tracker's two images are low-passed: the warp below resamples the previous frame
# (bilinear), and resampling a sharp image (the floor's checker edges, a pixel or two wide
# in the far rows) moves its fine detail towards whole pixels by an amount that depends on
# the warp's sub-pixel phase, which the body's pitch changes from frame to frame: tracked
# sharp, walking steps came out short (docs/odometry.md). Corners are found on the frame
# as it is.
TRACK_BLUR_PX = 1.0  # Gaussian sigma
MAX_CORNERS = 160  # features sought per frame
CORNER_QUALITY = 0.01  # of the strongest corner's response
CORNER_SPACING_PX = 4
# A larger window pulls a match short as the floor's perspective stretches the patch
# (15 px: -2 %, 21 px: -3 % of a step on the rendered floor); a smaller one is noisier.
LK_WINDOW = (11, 11)
LK_LEVELS = 2
LK_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 20, 0.03)
BORDER_PX = 4  # tracks this close to the image's sides or bottom are dropped
MAX_FB_ERROR_PX = 0.5  # forward-backward tracking error that rejects a track
MIN_RAY_DOWN = 0.05  # rays flatter than this (sin of depression) do not meet the floor usefully
RANSAC_TOL_M = 0.006  # ground-plane residual that makes an inlier
RANSAC_ROUNDS = 60
# The floor's tilt comes from the stance feet, a few hundredths of a degree off (the pots);
# a far point moves ~6 mm per 0.1 deg of pitch, so two frames whose tilts are off by
# different amounts disagree beyond the inlier tolerance at the far tracks. The inliers are
# sought under pitch differences up to PITCH_SPAN, so no frame is refused for it (refusing
# them biased the frames kept); the motion itself is fitted on the frames' own floors,
# whose tilt errors then cancel from one frame to the next.
PITCH_SPAN = 0.0025  # rad
PITCH_STEPS = 11
PITCH_PROBE = 1e-4  # rad: the finite difference of the floor points' pitch sensitivity
MIN_INLIERS = 12
MIN_INLIER_FRACTION = 0.5
SCALE_SIGMA = 0.02  # relative: the body height's uncertainty (the gait's bob) scales the step
# A frame's error is mostly common to all its tracks (the few corners of a patterned floor,
# features sliding along its lines), so it does not shrink with their number: measured
# against the sim's truth on walks (tests/test_odometry_drift.py), 2-3 mm and 0.08-0.1 deg.
FRAME_SIGMA_XY = 0.0025  # m
FRAME_SIGMA_YAW = 0.0016  # rad


@dataclass(frozen=True)
class Ground:
    """The floor under the body: the body origin's height over it and the body's tilt."""

    height: float
    roll: float = 0.0
    pitch: float = 0.0


def ground_from_feet(joints: np.ndarray, stance: np.ndarray) -> Ground | None:
    """The plane of the stance feet (18 joint angles, 6 stance flags), None under 3 feet.

    The feet stand on the floor the camera looks at, so this is the camera's floor, also
    on a slope; the inclinometer's tilt is gravity's, shaken by the body's accelerations
    (on a flat walk its error is several times the tilt itself)."""
    stance = np.asarray(stance, dtype=bool)
    if stance.sum() < 3:
        return None
    return ground_of_points(kinematics.feet_body(np.asarray(joints, dtype=float))[stance])


def ground_of_points(feet: np.ndarray) -> Ground:
    """The floor under foot-sphere centres (k >= 3, 3) given in the body frame."""
    centre = feet.mean(axis=0)
    normal = np.linalg.svd(feet - centre)[2][2]
    normal = normal if normal[2] > 0 else -normal
    return Ground(
        float(ROBOT.foot_radius - normal @ centre),
        float(math.atan2(normal[1], normal[2])),
        float(math.asin(-normal[0])),
    )


@dataclass(frozen=True)
class GroundCamera:
    """A pinhole camera on the body (geometry's CameraMount) at a frame size."""

    width: int
    height: int
    fovy_deg: float
    position: tuple[float, float, float]  # body frame
    rpy: tuple[float, float, float]  # camera frame in the body frame

    @classmethod
    def front(cls, width: int, height: int) -> GroundCamera:
        cam = ROBOT.camera
        return cls(width, height, cam.fovy_deg, cam.position, cam.rpy)

    @property
    def focal_px(self) -> float:
        return (self.height / 2) / math.tan(math.radians(self.fovy_deg) / 2)

    def rays_body(self, px: np.ndarray) -> np.ndarray:
        """(n, 3) unit rays in the body frame through pixel centres px (n, 2) (u right, v down)."""
        f = self.focal_px
        u = px[:, 0] + 0.5 - self.width / 2
        v = px[:, 1] + 0.5 - self.height / 2
        rays_cam = np.stack([np.full_like(u, f), -u, -v], axis=1)
        rays_cam /= np.linalg.norm(rays_cam, axis=1, keepdims=True)
        return rays_cam @ rpy_matrix(np.asarray(self.rpy)).T

    def ground_points(
        self, px: np.ndarray, body_height: float, roll: float = 0.0, pitch: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Where the pixels' rays meet the floor, (n, 2) in the level frame under the body
        (x forward, y left, yaw of the body), and a mask of the rays that meet it."""
        level = rpy_matrix(np.array([roll, pitch, 0.0]))
        rays = self.rays_body(px) @ level.T
        origin = level @ np.asarray(self.position) + np.array([0.0, 0.0, body_height])
        down = -rays[:, 2]
        ok = down > MIN_RAY_DOWN
        s = np.where(ok, origin[2] / np.where(ok, down, 1.0), 0.0)
        pts = origin[None, :2] + s[:, None] * rays[:, :2]
        return pts, ok

    def pixels_of(
        self, pts: np.ndarray, body_height: float, roll: float = 0.0, pitch: float = 0.0
    ) -> np.ndarray:
        """The pixels (n, 2) that see floor points pts (n, 2) of the level frame under the
        body: `ground_points` inverted."""
        level = rpy_matrix(np.array([roll, pitch, 0.0]))
        origin = level @ np.asarray(self.position) + np.array([0.0, 0.0, body_height])
        rays = np.column_stack([pts, np.zeros(len(pts))]) - origin
        cam = rays @ level @ rpy_matrix(np.asarray(self.rpy))  # level -> body -> camera
        f = self.focal_px
        u = -f * cam[:, 1] / cam[:, 0]
        v = -f * cam[:, 2] / cam[:, 0]
        return np.column_stack([u + self.width / 2 - 0.5, v + self.height / 2 - 0.5])

    def floor_rows(self, max_range: float, body_height: float) -> tuple[int, int]:
        """The image rows (first, last) that see the floor nearer than max_range, level body."""
        h = body_height + self.position[2]
        depression = math.atan2(h, max(max_range - self.position[0], 1e-3))
        top = self.height / 2 + self.focal_px * math.tan(depression - self.rpy[1]) - 0.5
        return max(0, int(math.ceil(top))), self.height - 1


@dataclass(frozen=True)
class Increment:
    """The body's planar motion between two frames, in the earlier frame's body axes."""

    dx: float
    dy: float
    dyaw: float
    sigma_xy: float  # m, 1-sigma of dx and dy
    sigma_yaw: float  # rad
    inliers: int
    tracked: int


def rigid_fit(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (2, 2) and translation (2,) with a ≈ R b + t, least squares (Kabsch)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    h = (b - cb).T @ (a - ca)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, d]) @ u.T
    return r, ca - r @ cb


def _pair_hypotheses(a: np.ndarray, b: np.ndarray, i: np.ndarray, j: np.ndarray):
    """Rigid fits a = R b + t of the point pairs (i, j), b (k, n, 2) for k floors at once:
    the rotations' cos and sin (k, m) and translations (k, m, 2)."""
    bi, bj = b[:, i], b[:, j]
    da, db = a[j] - a[i], bj - bi
    th = np.arctan2(db[..., 0] * da[..., 1] - db[..., 1] * da[..., 0], (db * da).sum(-1))
    c, s = np.cos(th), np.sin(th)
    mb, ma = 0.5 * (bi + bj), 0.5 * (a[i] + a[j])
    t = ma - np.stack([c * mb[..., 0] - s * mb[..., 1], s * mb[..., 0] + c * mb[..., 1]], -1)
    return c, s, t


def ransac_rigid(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator, db_dpitch: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The rigid motion most point pairs agree on (a ≈ R b + t) and its inlier mask.

    With `db_dpitch` (n, 2), how b moves per radian of the later frame's pitch, the inliers
    are those of the best hypothesis over pitch differences within PITCH_SPAN; the motion
    returned is then the least-squares fit of those inliers as given."""
    n = len(a)
    if n < MIN_INLIERS:
        return None
    pairs = np.array([rng.choice(n, 2, replace=False) for _ in range(RANSAC_ROUNDS)])
    pairs = pairs[np.linalg.norm(b[pairs[:, 0]] - b[pairs[:, 1]], axis=1) >= 0.02]
    if len(pairs) == 0:
        return None
    steps = 1 if db_dpitch is None else PITCH_STEPS
    dps = np.linspace(-PITCH_SPAN, PITCH_SPAN, steps) if steps > 1 else np.zeros(1)
    db_dpitch = np.zeros_like(b) if db_dpitch is None else db_dpitch
    bd = b[None] + dps[:, None, None] * db_dpitch[None]  # (k, n, 2)
    c, s, t = _pair_hypotheses(a, bd, pairs[:, 0], pairs[:, 1])
    x, y = bd[:, None, :, 0], bd[:, None, :, 1]
    ex = a[:, 0] - (c[..., None] * x - s[..., None] * y + t[..., 0:1])
    ey = a[:, 1] - (s[..., None] * x + c[..., None] * y + t[..., 1:2])
    inl = ex**2 + ey**2 < RANSAC_TOL_M**2  # (k, m, n)
    # Most inliers; among equals the smallest pitch difference (the feet's own is likeliest).
    count = inl.sum(-1) * (steps + 1) - np.abs(np.arange(steps) - steps // 2)[:, None]
    k, m = np.unravel_index(np.argmax(count), count.shape)
    best = inl[k, m]
    if best.sum() < max(MIN_INLIERS, MIN_INLIER_FRACTION * n):
        return None
    for _ in range(2):
        r, tt = rigid_fit(a[best], bd[k][best])
        best = np.linalg.norm(a - (bd[k] @ r.T + tt), axis=1) < RANSAC_TOL_M
        if best.sum() < MIN_INLIERS:
            return None
    r, tt = rigid_fit(a[best], b[best])
    return r, tt, best


class GroundVO:
    """Frame to frame visual odometry; `step(gray, ground)` per frame."""

    def __init__(self, cam: GroundCamera, max_range: float = 1.2, seed: int = 0):
        self.cam = cam
        self.max_range = max_range
        self.seed = seed
        self._prev: tuple[np.ndarray, Ground] | None = None
        self.frames = 0
        self.rejected = 0

    def reset(self) -> None:
        self._prev = None

    def step(self, gray: np.ndarray, ground: Ground, predict=None) -> Increment | None:
        """The motion since the previous frame (None: first frame, or too few floor tracks).
        `predict` (dx, dy, dyaw), the legs' guess of it, only tells the tracker where to look."""
        prev, self._prev = self._prev, (gray, ground)
        self.frames += 1
        if prev is None:
            return None
        inc = self._increment(prev, self._prev, (0.0, 0.0, 0.0) if predict is None else predict)
        if inc is None:
            self.rejected += 1
        return inc

    def _corners(self, gray: np.ndarray, height: float, valid: np.ndarray) -> np.ndarray | None:
        top, bottom = self.cam.floor_rows(self.max_range, height)
        mask = np.zeros_like(gray)
        mask[top : bottom + 1] = 255
        mask &= valid
        pts = cv2.goodFeaturesToTrack(
            gray, MAX_CORNERS, CORNER_QUALITY, CORNER_SPACING_PX, mask=mask
        )
        return None if pts is None else pts.astype(np.float32)

    def _inside(self, px: np.ndarray) -> np.ndarray:
        """Pixels away from the border: a corner leaving the image is tracked short."""
        m = BORDER_PX
        return (
            (px[:, 0] >= m)
            & (px[:, 0] < self.cam.width - m)
            & (px[:, 1] >= 0)
            & (px[:, 1] < self.cam.height - m)
        )

    def floor_homography(self, f0: Ground, f1: Ground, predict) -> np.ndarray | None:
        """H (3, 3): the pixel of the previous frame (ground f0) that sees the floor point a
        pixel of this frame (ground f1) sees, had the body moved by `predict`."""
        top, bottom = self.cam.floor_rows(self.max_range, f1.height)
        u, v = np.meshgrid(
            np.linspace(0, self.cam.width - 1, 5), np.linspace(top, bottom, 5), indexing="xy"
        )
        px1 = np.column_stack([u.ravel(), v.ravel()])
        b, ok = self.cam.ground_points(px1, f1.height, f1.roll, f1.pitch)
        if ok.sum() < 4:
            return None
        c, s = math.cos(predict[2]), math.sin(predict[2])
        a = b[ok] @ np.array([[c, s], [-s, c]]) + np.array([predict[0], predict[1]])
        px0 = self.cam.pixels_of(a, f0.height, f0.roll, f0.pitch)
        h, _ = cv2.findHomography(px1[ok].astype(np.float32), px0.astype(np.float32), 0)
        return h

    def _increment(self, prev, cur, predict) -> Increment | None:
        g0, f0 = prev
        g1, f1 = cur
        # The previous frame warped to where the floor should be now: the tracker then only
        # finds what the prediction missed, on patches the perspective no longer stretches
        # (LK assumes a patch only shifts; unwarped, steps came out several % short).
        hom = self.floor_homography(f0, f1, predict)
        if hom is None:
            return None
        size = (self.cam.width, self.cam.height)
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        warped = cv2.warpPerspective(g0, hom, size, flags=flags)
        valid = cv2.warpPerspective(np.full_like(g0, 255), hom, size, flags=flags)
        valid = cv2.erode(valid, np.ones((2 * BORDER_PX + 1,) * 2, np.uint8))
        pts1 = self._corners(g1, f1.height, valid)
        if pts1 is None or len(pts1) < MIN_INLIERS:
            return None
        lk = dict(winSize=LK_WINDOW, maxLevel=LK_LEVELS, criteria=LK_CRITERIA)
        s1 = cv2.GaussianBlur(g1, (0, 0), TRACK_BLUR_PX)
        sw = cv2.GaussianBlur(warped, (0, 0), TRACK_BLUR_PX)
        ptsw, st1, _ = cv2.calcOpticalFlowPyrLK(s1, sw, pts1, None, **lk)
        back, st0, _ = cv2.calcOpticalFlowPyrLK(sw, s1, ptsw, None, **lk)
        fb = np.linalg.norm((back - pts1).reshape(-1, 2), axis=1)
        good = (st1.ravel() == 1) & (st0.ravel() == 1) & (fb < MAX_FB_ERROR_PX)
        b_px = pts1.reshape(-1, 2)[good]
        a_px = cv2.perspectiveTransform(ptsw.reshape(-1, 1, 2)[good], hom).reshape(-1, 2)
        inside = self._inside(a_px) & self._inside(b_px)
        a_px, b_px = a_px[inside], b_px[inside]
        if len(b_px) < MIN_INLIERS:
            return None
        a, ok_a = self.cam.ground_points(a_px.astype(float), f0.height, f0.roll, f0.pitch)
        b, ok_b = self.cam.ground_points(b_px.astype(float), f1.height, f1.roll, f1.pitch)
        ok = ok_a & ok_b & (a[:, 0] < self.max_range + 0.3)
        # Seeded per frame pair: a fit depends on its two frames alone, not on how many
        # came before (a dropped or late frame in one run must not change the next fits).
        tilted, _ = self.cam.ground_points(
            b_px.astype(float), f1.height, f1.roll, f1.pitch + PITCH_PROBE
        )
        db_dpitch = (tilted - b) / PITCH_PROBE
        fit = ransac_rigid(a[ok], b[ok], np.random.default_rng(self.seed), db_dpitch[ok])
        if fit is None:
            return None
        r, t, inl = fit
        # A floor point at b in the new body's level frame is at a = R b + t in the old:
        # (R, t) is the new body pose in the old one, the increment the odometry adds.
        res = np.linalg.norm(a[ok][inl] - (b[ok][inl] @ r.T + t), axis=1)
        n = int(inl.sum())
        rms = float(np.sqrt(np.mean(res**2)))
        spread = float(np.sqrt(np.mean(np.sum((b[ok][inl] - b[ok][inl].mean(0)) ** 2, axis=1))))
        step = float(np.hypot(*t))
        sigma_xy = float(np.linalg.norm([rms / math.sqrt(n), SCALE_SIGMA * step, FRAME_SIGMA_XY]))
        sigma_yaw = math.hypot(rms / max(spread, 1e-3) / math.sqrt(n), FRAME_SIGMA_YAW)
        return Increment(
            float(t[0]),
            float(t[1]),
            float(math.atan2(r[1, 0], r[0, 0])),
            sigma_xy,
            sigma_yaw,
            n,
            int(ok.sum()),
        )
