"""Obstacle detection from the front camera: floor model, free-space boundary, ground distances.

The paper's layer 2 analyses the camera images "to detect the obstacle, its distance and
free space". With a calibrated camera on a level body, the ground is a plane: every
image row below the horizon maps to one distance. The floor's appearance is learned
from the bottom strip of each frame (the ground right in front of the robot, which the
robot has just walked over); walking up each column from the bottom, the first pixels
that do not look like that floor mark the free-space boundary, and its row gives the
obstacle's distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

# Rows looking down less than this are taken as the horizon (no finite ground distance).
MIN_DEPRESSION_RAD = 1e-3
# The floor strip is modelled by two tones (a checkered or patterned floor) when it has
# at least this many pixels; k-means stops after 20 rounds or a 0.5 move, best of 2.
TWO_TONE_MIN_PIXELS = 8
KMEANS_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
KMEANS_ATTEMPTS = 2
KMEANS_SEED = 12345
FLOOR_MEMORY_FRAMES = 30  # 3 s of frames at 10 Hz (FloorMemory)
SMOOTH_COLS = 15  # the free direction is chosen on the free distance averaged this wide
NEAR_TIE = 0.95  # directions this close to the freest go to the straightest of them
FULL_CONFIDENCE_WIDTHS = 4  # a detection this many min_width_cols wide has confidence 1


@dataclass(frozen=True)
class CameraModel:
    width: int
    height: int
    fovy_deg: float
    height_m: float  # optical centre above the ground
    pitch: float  # rad, positive looks down
    x_offset: float  # m, camera ahead of the body origin

    @property
    def focal_px(self) -> float:
        return (self.height / 2) / math.tan(math.radians(self.fovy_deg) / 2)

    def row_distance(self, rows: np.ndarray) -> np.ndarray:
        """Ground distance (m, along the optical axis' heading) seen at image rows; inf above
        the horizon."""
        depression = self.pitch + np.arctan((rows + 0.5 - self.height / 2) / self.focal_px)
        with np.errstate(divide="ignore"):
            d = np.where(
                depression > MIN_DEPRESSION_RAD, self.height_m / np.tan(depression), np.inf
            )
        return d

    def col_bearing(self, cols: np.ndarray) -> np.ndarray:
        """Bearing (rad, left positive) of image columns."""
        return -np.arctan((cols + 0.5 - self.width / 2) / self.focal_px)

    def ground_xy(self, cols: np.ndarray, forward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame (x, y) of the ground points `forward` m ahead of the camera seen in
        image columns `cols`: a row sees one forward distance, the column's ray its side."""
        right = (cols + 0.5 - self.width / 2) / self.focal_px
        down = np.tan(np.arctan2(self.height_m, forward) - self.pitch)
        lateral = -right * forward / (math.cos(self.pitch) - math.sin(self.pitch) * down)
        return self.x_offset + forward, lateral

    def horizon_row(self) -> float:
        return self.height / 2 - self.focal_px * math.tan(self.pitch) - 0.5


@dataclass(frozen=True)
class DetectParams:
    floor_strip: float = 0.12  # bottom fraction of the image that is floor
    threshold: float = 18.0  # Lab distance from the floor model that is not floor
    min_run: int = 3  # rows in a column that must be non-floor
    min_width_cols: int = 4  # narrower detections are noise
    seam_cols: int = 11  # vertical features up to this wide are floor texture
    max_range: float = 1.5  # m; beyond this everything is free
    group_tolerance: float = 0.15  # relative distance change that splits obstacles


@dataclass
class Detection:
    distance: float  # m from the body origin, straight ahead along the bearing
    bearing: float  # rad
    width: float  # m
    x: float  # body frame
    y: float
    confidence: float
    height: float = 0.0  # m, an upper bound (see edge_heights); 0: not measured


@dataclass
class Frame:
    """What one frame shows: obstacles, the free bearing, and per image column the free
    distance (m, ahead of the camera) and the height bound of what ends it (m; 0: free)."""

    detections: list[Detection]
    free_bearing: float
    free: np.ndarray
    heights: np.ndarray


class FloorMemory:
    """The floor's tones of the last frames. The bottom strip sometimes shows only one tone
    of a two-tone floor (the robot stands on one square of a checkerboard): then the other
    tone, a few rows up, would be an obstacle. Remembered tones stay floor for
    `FLOOR_MEMORY_FRAMES` frames after they were last seen in the strip."""

    def __init__(self, same: float):
        self.same = same  # Lab distance within which two tones are one
        self.tones: list[tuple[np.ndarray, int]] = []  # (Lab centre, frame last seen)
        self.frame = 0

    def update(self, centres: np.ndarray) -> np.ndarray:
        """This frame's strip tones in, every remembered tone out."""
        self.frame += 1
        for c in centres:
            for i, (t, _) in enumerate(self.tones):
                if np.linalg.norm(t - c) < self.same:
                    self.tones[i] = (c, self.frame)
                    break
            else:
                self.tones.append((c, self.frame))
        self.tones = [(t, f) for t, f in self.tones if self.frame - f < FLOOR_MEMORY_FRAMES]
        return np.array([t for t, _ in self.tones], np.float32)


def floor_distance(lab: np.ndarray, tones: np.ndarray) -> np.ndarray:
    """Per pixel, the Lab distance to the floor: to the nearest of its tones, or to a blend
    of two of them. Far away a pixel covers several squares of a patterned floor, and its
    colour is a mix of the tones (the far checkerboard is the tones' average); a mix lies
    on the segment between them."""
    px = lab.reshape(-1, 3)
    d = np.min(np.linalg.norm(px[:, None, :] - tones[None], axis=-1), axis=-1)
    for i in range(len(tones)):
        for j in range(i + 1, len(tones)):
            a, ab = tones[i], tones[j] - tones[i]
            w = np.clip((px - a) @ ab / max(float(ab @ ab), 1e-9), 0.0, 1.0)
            d = np.minimum(d, np.linalg.norm(px - (a + w[:, None] * ab), axis=-1))
    return d.reshape(lab.shape[:-1])


def floor_mask(bgr: np.ndarray, p: DetectParams, memory: FloorMemory | None = None) -> np.ndarray:
    """True where a pixel does not look like the floor strip at the bottom of the frame (or,
    with a memory, like the floor of the last frames' strips)."""
    return mask_of(floor_image(bgr, p, memory), p)


def floor_image(bgr: np.ndarray, p: DetectParams, memory: FloorMemory | None = None) -> np.ndarray:
    """Per pixel, its Lab distance to the floor the strip (and the memory) shows."""
    lab = cv2.cvtColor(bgr, cv2.COLOR_BGR2LAB).astype(np.float32)
    h = lab.shape[0]
    strip = lab[int(h * (1 - p.floor_strip)) :].reshape(-1, 3)
    k = 2 if len(strip) >= TWO_TONE_MIN_PIXELS else 1
    # k-means draws its first centres from OpenCV's RNG, one per thread and advanced by
    # every call: seeded here, a frame's result depends on the frame alone (a lockstep run
    # repeats, whichever Zenoh thread delivers the frame and however many came before).
    cv2.setRNGSeed(KMEANS_SEED)
    _, _, centres = cv2.kmeans(
        strip, k, None, KMEANS_CRITERIA, KMEANS_ATTEMPTS, cv2.KMEANS_PP_CENTERS
    )
    if memory is not None:
        centres = memory.update(centres)
    return floor_distance(lab, centres)


def mask_of(dist: np.ndarray, p: DetectParams) -> np.ndarray:
    mask = (dist > p.threshold).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    return mask.astype(bool)


def edge_rows(dist: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Per column, where the obstacle above row `rows` meets the floor, in rows (sub-pixel,
    the image coordinate minus 0.5 as `row_distance` takes it): where the floor distance
    crosses half-way from the obstacle's level (its bottom rows) to the floor's (the rows
    below). A row holds the bottom edge part-way: at 1.5 m one row is 0.15 m of ground."""
    out = rows.astype(float)
    h = dist.shape[0]
    for c in np.nonzero((rows >= 2) & (rows < h - 4))[0]:
        r = rows[c]
        col = dist[:, c]
        obs = float(np.median(col[r - 2 : r + 1]))
        floor = float(np.median(col[r + 2 : r + 5]))
        mid = 0.5 * (obs + floor)
        for k in (r - 1, r, r + 1):  # the crossing between row k and k + 1
            if col[k] >= mid > col[k + 1]:
                out[c] = k + (col[k] - mid) / (col[k] - col[k + 1])
                break
    return out


def free_rows(mask: np.ndarray, cam: CameraModel, p: DetectParams) -> np.ndarray:
    """Per column, the lowest image row where an obstacle starts (-1 if free to the horizon)."""
    h, w = mask.shape
    top = max(0, int(math.ceil(cam.horizon_row())))
    out = np.full(w, -1, dtype=int)
    # A run of `min_run` non-floor rows: a 1-D erosion along each column.
    run = np.ones_like(mask[top:], dtype=bool)
    for k in range(p.min_run):
        shifted = np.zeros_like(run)
        shifted[: run.shape[0] - k] = mask[top + k :]
        run &= shifted
    for c in range(w):
        rows = np.nonzero(run[:, c])[0]
        if len(rows):
            out[c] = top + rows.max() + p.min_run - 1
    return out


TALL_M = 10.0  # the height bound of something that reaches the top of the image


def edge_heights(mask: np.ndarray, rows: np.ndarray, cam: CameraModel) -> np.ndarray:
    """Per column, an upper bound of the height (m) of what ends the free space there (0
    where free). The non-floor run above the bottom edge is taken as a wall standing at the
    edge's distance: a box whose top face is in view reaches higher in the image than its
    front face alone, so the bound is never below the true height (conservative: a low but
    deep box may be called too tall to walk over, never the other way round)."""
    out = np.zeros(cam.width)
    for c in np.nonzero(rows >= 0)[0]:
        col = mask[: rows[c] + 1, c][::-1]
        run = int(np.argmin(col)) if not col.all() else len(col)
        top = rows[c] - run + 1
        if top <= 0:
            out[c] = TALL_M
            continue
        d = float(cam.row_distance(np.array([float(rows[c])]))[0])
        dep = cam.pitch + math.atan((top + 0.5 - cam.height / 2) / cam.focal_px)
        out[c] = max(0.0, cam.height_m - d * math.tan(dep))
    return out


def _running(values: np.ndarray, k: int, fn) -> np.ndarray:
    padded = np.pad(values, k // 2, mode="edge")
    return fn(np.lib.stride_tricks.sliding_window_view(padded, k), axis=-1)


def detect(
    bgr: np.ndarray, cam: CameraModel, p: DetectParams = DetectParams()
) -> tuple[list[Detection], float, np.ndarray]:
    """Obstacles, the free bearing (rad) and the per-column free distance (m) of one frame."""
    f = detect_frame(bgr, cam, p)
    return f.detections, f.free_bearing, f.free


def detect_frame(
    bgr: np.ndarray, cam: CameraModel, p: DetectParams = DetectParams(), memory=None
) -> Frame:
    """Everything `Frame` holds, of one frame (`memory`: a FloorMemory of the last ones)."""
    fdist = floor_image(bgr, p, memory)
    mask = mask_of(fdist, p)
    rows = free_rows(mask, cam, p)
    cols = np.arange(cam.width)
    dist = np.where(rows >= 0, cam.row_distance(edge_rows(fdist, rows)), np.inf)
    free = np.where(np.isfinite(dist) & (dist < p.max_range), dist, p.max_range)
    # Thin vertical features (a seam in the floor, a pole farther than it looks) are not
    # obstacles to a walking robot: a running median across columns removes them.
    k = 2 * (p.seam_cols // 2) + 1
    free = _running(free, k, np.median)
    # The heights' bound stays a bound: the widest of the neighbours', where not free.
    heights = np.where(free < p.max_range, _running(edge_heights(mask, rows, cam), k, np.max), 0)
    bearing = cam.col_bearing(cols.astype(float))
    detections: list[Detection] = []
    start = None
    for c in range(cam.width + 1):
        inside = c < cam.width and free[c] < p.max_range
        if (
            inside
            and start is not None
            and abs(free[c] - free[c - 1]) > p.group_tolerance * free[c - 1]
        ):
            detections += _group(start, c, free, bearing, cam, p, heights)
            start = c
        elif inside and start is None:
            start = c
        elif not inside and start is not None:
            detections += _group(start, c, free, bearing, cam, p, heights)
            start = None
    # Widest free direction: smooth the free distance and take its best column.
    window = np.ones(SMOOTH_COLS) / SMOOTH_COLS
    smooth = np.convolve(np.pad(free, SMOOTH_COLS // 2, mode="edge"), window, mode="valid")
    best = np.nonzero(smooth >= NEAR_TIE * smooth.max())[0]
    free_bearing = float(bearing[best[np.argmin(np.abs(bearing[best]))]])
    return Frame(detections, free_bearing, free, heights)


def _group(
    a: int, b: int, free, bearing, cam: CameraModel, p: DetectParams, heights
) -> list[Detection]:
    if b - a < p.min_width_cols:
        return []
    # Each column's edge as a ground point (a row is a forward distance, not a range): the
    # nearest of them is the obstacle's distance, the middle of its extent its bearing.
    x, y = cam.ground_xy(np.arange(a, b, dtype=float), free[a:b])
    near = int(np.argmin(np.hypot(x, y)))
    left, right = math.atan2(y[0], x[0]), math.atan2(y[-1], x[-1])
    brg = 0.5 * (left + right)
    width = float(np.hypot(x[0] - x[-1], y[0] - y[-1]))
    conf = min(1.0, (b - a) / (FULL_CONFIDENCE_WIDTHS * p.min_width_cols))
    height = float(np.max(heights[a:b]))
    dist = float(np.hypot(x[near], y[near]))
    return [Detection(dist, brg, width, dist * math.cos(brg), dist * math.sin(brg), conf, height)]
