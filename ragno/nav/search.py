"""Path search on the map: clearance from obstacles, A* on the inflated grid, straight legs.

The robot's footprint is taken as a disc of its standing half-width turning to face its
path (docs/planning.md): a cell is open when its distance to the nearest blocking cell
exceeds that half-width plus the clearance, and no less than the footprint corners'
reach plus theirs (`inflation`: the grid inflated). A* searches the open
cells, 8-connected, with the octile distance as its heuristic (admissible: no step costs
less than its length), so the path it returns is the shortest open one; a step nearer
than `soft` to an obstacle costs more, so among nearly equal paths the one through the
middle of a gap wins. Unknown cells are open: what the camera has not seen is assumed
walkable, and the route is searched again when the map changes. The cell path is then
pulled straight: the fewest legs whose every point is open.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import cv2
import numpy as np

SQRT2 = math.sqrt(2.0)
_STEPS = ((0, 1, 1.0), (1, 0, 1.0), (0, -1, 1.0), (-1, 0, 1.0)) + tuple(
    (dr, dc, SQRT2) for dr in (-1, 1) for dc in (-1, 1)
)


def inflation(half_width: float, clearance: float, reach: float, corner_clearance: float) -> float:
    """How far from an obstacle a route keeps the body origin: the footprint's half-width
    plus `clearance` (passing with the body along the route), and no less than its
    corners' reach plus `corner_clearance` (turning round a box's corner, the body is
    turned to it: the disc of the half-width alone let a corner onto a box)."""
    return max(half_width + clearance, reach + corner_clearance)


@dataclass(frozen=True)
class SearchParams:
    inflation: float  # m: half-width + clearance; nearer cells are closed
    footprint: float  # m: the half-width alone (a robot already nearer may back out)
    soft: float = 0.15  # m beyond the inflation where steps cost more
    soft_cost: float = 2.0  # extra cost per metre at the inflation's edge (falls to 0)
    escape: float = 0.4  # m around the start where cells down to `footprint` are open


def clearance(blocking: np.ndarray, resolution: float) -> np.ndarray:
    """Distance (m) from every cell centre to the nearest blocking cell's edge (inf: none)."""
    if not blocking.any():
        return np.full(blocking.shape, np.inf, np.float32)
    free = (~blocking).astype(np.uint8)
    d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    # distanceTransform measures centre to centre; the obstacle fills its cell.
    return np.maximum(d * resolution - resolution / 2, 0.0).astype(np.float32)


def open_cells(dist: np.ndarray, start: tuple[int, int], p: SearchParams, res: float):
    """Cells the search may enter: beyond the inflation, or near the start beyond the
    footprint (so a robot that finds itself too near an obstacle can walk away)."""
    ok = dist > p.inflation
    r0, c0 = start
    k = int(math.ceil(p.escape / res))
    rs, cs = slice(max(0, r0 - k), r0 + k + 1), slice(max(0, c0 - k), c0 + k + 1)
    ok[rs, cs] |= dist[rs, cs] > p.footprint
    return ok


def astar(
    ok: np.ndarray, dist: np.ndarray, start: tuple[int, int], goal: tuple[int, int], p, res
) -> list[tuple[int, int]] | None:
    """The cheapest open 8-connected cell path from start to goal, None if there is none.
    The start cell is always allowed (the robot is there)."""
    h, w = ok.shape
    if not ok[goal]:
        return None
    okf = ok.ravel()
    penalty = (np.clip(1.0 - (dist - p.inflation) / p.soft, 0.0, 1.0) * p.soft_cost * res).ravel()
    gr, gc = goal
    s, g = start[0] * w + start[1], goal[0] * w + goal[1]
    best = {s: 0.0}
    came = {s: -1}
    heap = [(0.0, s)]
    while heap:
        _, u = heapq.heappop(heap)
        if u == g:
            break
        gu = best[u]
        ur, uc = divmod(u, w)
        for dr, dc, k in _STEPS:
            r, c = ur + dr, uc + dc
            if not (0 <= r < h and 0 <= c < w):
                continue
            v = r * w + c
            if not okf[v]:
                continue
            if k > 1.0 and not (okf[ur * w + c] and okf[r * w + uc]):
                continue  # no corner cutting past a closed cell
            cost = gu + k * res + penalty[v] * k
            if cost < best.get(v, math.inf):
                best[v] = cost
                came[v] = u
                ar, ac = abs(r - gr), abs(c - gc)
                heur = (max(ar, ac) + (SQRT2 - 1) * min(ar, ac)) * res
                heapq.heappush(heap, (cost + heur, v))
    if g not in came:
        return None
    out, v = [], g
    while v != -1:
        out.append(divmod(v, w))
        v = came[v]
    return out[::-1]


def line_open(ok: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Every cell the straight line between two cell centres passes is open."""
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1])) * 2) + 1
    rs = np.rint(np.linspace(a[0], b[0], n + 1)).astype(int)
    cs = np.rint(np.linspace(a[1], b[1], n + 1)).astype(int)
    return bool(ok[rs, cs].all())


def pull_straight(ok: np.ndarray, cells: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The corners of `cells` kept where a straight leg would leave the open cells (each
    leg runs as far along the path as it can: one line test a cell)."""
    if len(cells) <= 2:
        return list(cells)
    out = [cells[0]]
    i, j = 0, 1
    while j < len(cells) - 1:
        if line_open(ok, cells[i], cells[j + 1]):
            j += 1
            continue
        out.append(cells[j])
        i, j = j, j + 1
    out.append(cells[-1])
    return out
