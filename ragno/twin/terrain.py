"""A scenario's terrain as MJCF: planes and boxes, a heightfield for rough, obstacle blocks."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ragno.scenario import Obstacle, Terrain, ground_level

TERRAIN_GROUP = 2  # geom group of the ground (ray casts for placement use it)
# Collision bits: robot geoms are contype=2 conaffinity=1, the ground contype=1
# conaffinity=2, so the robot touches the ground but neither itself nor other ground geoms.
GROUND_BITS = 'contype="1" conaffinity="2"'
BOX_HALF_THICKNESS = 0.05  # m; boxes are thick so a foot can never tunnel through
MAX_HFIELD_CELLS = 600  # per side: bounds memory and compile time


@dataclass
class TerrainModel:
    """MJCF fragments of a terrain, and a heightfield to copy in after compiling."""

    assets: str
    geoms: str
    hfield: np.ndarray | None = None  # (nrow, ncol) in [0, 1], rows along y
    notes: list[str] = field(default_factory=list)


def contact_params(
    softness: float, timestep: float
) -> tuple[tuple[float, float], tuple[float, float, float]]:
    """(solref, solimp) for softness 0 (rigid) .. 1 (soft).

    solref's time constant goes geometrically from 2.5 timesteps (the stiffest MuJoCo
    integrates stably; ~0.1 mm sinking under this robot) to 40 ms (~1 cm, mud or sand),
    critically damped; solimp's impedance lowers and its transition widens with it.
    """
    s = min(max(softness, 0.0), 1.0)
    stiff = max(2.5 * timestep, 0.004)
    timeconst = stiff * (0.04 / stiff) ** s
    solimp = (0.9 - 0.3 * s, 0.95, 0.001 + 0.009 * s)
    return (timeconst, 1.0), solimp


def _fmt(v) -> str:
    return " ".join(f"{float(x):.10g}" for x in np.ravel(v))


def _direction(axis: str) -> np.ndarray:
    sign = -1.0 if axis.startswith("-") else 1.0
    return sign * (np.array([1.0, 0.0]) if axis.endswith("x") else np.array([0.0, 1.0]))


class _Builder:
    def __init__(self, terrain: Terrain, timestep: float):
        solref, solimp = contact_params(terrain.softness, timestep)
        # priority=1: the ground's friction and softness decide every robot contact
        # (MuJoCo would otherwise take the max friction of the two geoms).
        self.common = (
            f'{GROUND_BITS} group="{TERRAIN_GROUP}" priority="1" '
            f'friction="{terrain.friction:.6g} 0.005 0.0001" '
            f'solref="{_fmt(solref)}" solimp="{_fmt(solimp)}" condim="3"'
        )
        self.geoms: list[str] = []
        self.n = 0

    def plane(self, z: float, half: float, quat=None, pos_xy=(0.0, 0.0)) -> None:
        q = f' quat="{_fmt(quat)}"' if quat is not None else ""
        self.geoms.append(
            f'<geom name="ground{self.n}" type="plane" '
            f'pos="{pos_xy[0]:.6g} {pos_xy[1]:.6g} {z:.6g}"{q} '
            f'size="{half:.6g} {half:.6g} 0.05" material="ground" {self.common}/>'
        )
        self.n += 1

    def box(self, center, half, xyaxes=None, material="block") -> None:
        axes = f' xyaxes="{_fmt(xyaxes)}"' if xyaxes is not None else ""
        self.geoms.append(
            f'<geom name="ground{self.n}" type="box" pos="{_fmt(center)}"{axes} '
            f'size="{_fmt(half)}" material="{material}" {self.common}/>'
        )
        self.n += 1

    def box_xy(self, x0, x1, y0, y1, top, bottom, material="block") -> None:
        self.box(
            ((x0 + x1) / 2, (y0 + y1) / 2, (top + bottom) / 2),
            ((x1 - x0) / 2, (y1 - y0) / 2, (top - bottom) / 2),
            material=material,
        )


_ASSETS = """
<texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.9 0.9 0.95"
         width="64" height="64"/>
<texture name="grid" type="2d" builtin="checker" rgb1="0.45 0.42 0.38" rgb2="0.6 0.57 0.52"
         width="256" height="256" mark="edge" markrgb="0.3 0.3 0.3"/>
<material name="ground" texture="grid" texrepeat="5 5" texuniform="true" reflectance="0"/>
<material name="block" rgba="0.55 0.45 0.35 1"/>
<material name="obstacle" rgba="0.75 0.22 0.15 1"/>
"""


def build_terrain(
    terrain: Terrain, timestep: float, start_xy: tuple[float, float] = (0.0, 0.0)
) -> TerrainModel:
    """MJCF <asset> and <worldbody> pieces of `terrain` (see docs/scenarios.md)."""
    b = _Builder(terrain, timestep)
    half = terrain.extent / 2
    assets, hfield, notes = _ASSETS, None, []
    kind = terrain.kind
    if kind == "flat":
        b.plane(0.0, half)
    elif kind == "slope":
        _slope(b, terrain, half)
    elif kind == "steps":
        levels = [0.0] + [terrain.height * (k + 1) for k in range(len(terrain.at_x))]
        edges = [-half, *terrain.at_x, half]
        base = min(levels)
        b.plane(base, half)
        for j, top in enumerate(levels):
            if top > base + 1e-9:
                b.box_xy(edges[j], edges[j + 1], -half, half, top, base - BOX_HALF_THICKNESS)
    elif kind == "holes":
        _holes(b, terrain, half)
    elif kind == "rough":
        hfield, side, res = rough_heights(terrain, start_xy)
        if res > terrain.resolution + 1e-12:
            notes.append(
                f"rough patch {side:.2f} m at {res * 1000:.1f} mm cells "
                f"(capped at {MAX_HFIELD_CELLS} cells a side)"
            )
        amp = max(terrain.amplitude, 1e-4)
        assets += (
            f'<hfield name="rough" nrow="{hfield.shape[0]}" ncol="{hfield.shape[1]}" '
            f'size="{side / 2:.6g} {side / 2:.6g} {amp:.6g} {BOX_HALF_THICKNESS}"/>'
        )
        # Heights span [-amp/2, +amp/2]; the plane around the patch lies at its lowest level.
        b.geoms.append(
            f'<geom name="rough" type="hfield" hfield="rough" '
            f'pos="{start_xy[0]:.6g} {start_xy[1]:.6g} {-amp / 2:.6g}" '
            f'material="ground" {b.common}/>'
        )
        b.plane(-amp / 2, half)
    else:
        raise ValueError(f"unknown terrain kind {kind!r}")
    for k, ob in enumerate(terrain.obstacles):
        b.geoms.append(obstacle_geom(ob, terrain, k, b.common))
    return TerrainModel(assets=assets, geoms="\n".join(b.geoms), hfield=hfield, notes=notes)


def obstacle_geom(ob: Obstacle, terrain: Terrain, k: int, common: str) -> str:
    """A scenario obstacle as a box geom (`obstacle<k>`): `height` above the ground under its
    centre, its bottom sunk below the ground under every corner so no foot slips beneath.
    It collides with the robot like the ground does (GROUND_BITS)."""
    if ob.kind != "box":
        raise ValueError(f"unknown obstacle kind {ob.kind!r}")
    bottom = min(ground_level(terrain, x, y) for x, y in ob.corners()) - BOX_HALF_THICKNESS
    top = ground_level(terrain, ob.x, ob.y) + ob.height
    a = math.radians(ob.yaw_deg)
    axes = (math.cos(a), math.sin(a), 0.0, -math.sin(a), math.cos(a), 0.0)
    return (
        f'<geom name="obstacle{k}" type="box" pos="{ob.x:.6g} {ob.y:.6g} '
        f'{(top + bottom) / 2:.6g}" xyaxes="{_fmt(axes)}" '
        f'size="{ob.size_x / 2:.6g} {ob.size_y / 2:.6g} {(top - bottom) / 2:.6g}" '
        f'material="obstacle" {common}/>'
    )


def _slope(b: _Builder, t: Terrain, half: float) -> None:
    a = math.radians(t.angle_deg)
    d = _direction(t.axis)
    up = np.array([math.cos(a) * d[0], math.cos(a) * d[1], math.sin(a)])  # up the slope
    n = np.array([-math.sin(a) * d[0], -math.sin(a) * d[1], math.cos(a)])  # surface normal
    side = np.cross(n, up)
    if t.at is None:
        # One tilted plane through the origin: the whole ground is the slope.
        b.plane(0.0, half, quat=_quat_from_axes(up, side, n))
        return
    p0 = np.array([t.at * d[0], t.at * d[1], 0.0])
    length = half - t.at + 1.0
    ramp_center = p0 + up * length / 2 - n * BOX_HALF_THICKNESS
    ramp_half = (length / 2, half, BOX_HALF_THICKNESS)
    if a >= 0:
        # Uphill: the flat plane continues under the ramp, a thick box on top of it.
        b.plane(0.0, half)
    else:
        # Downhill: an infinite plane at z = 0 would cover the ramp, so the flat part is
        # a box too, above a floor plane below the ramp's lowest point.
        flat = half + t.at
        dir3 = np.array([d[0], d[1], 0.0])
        b.box(
            p0 - dir3 * flat / 2 - np.array([0, 0, BOX_HALF_THICKNESS]),
            (flat / 2, half, BOX_HALF_THICKNESS),
            xyaxes=np.concatenate([dir3, np.cross([0, 0, 1.0], dir3)]),
            material="ground",
        )
        b.plane(length * math.sin(a) - 1.0, half)
    b.box(ramp_center, ramp_half, xyaxes=np.concatenate([up, side]), material="ground")


def _quat_from_axes(x, y, z) -> np.ndarray:
    """Quaternion (w, x, y, z) of the rotation whose columns are the axes x, y, z."""
    r = np.column_stack([x, y, z])
    w = math.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    if w > 1e-6:
        return np.array(
            [
                w,
                (r[2, 1] - r[1, 2]) / (4 * w),
                (r[0, 2] - r[2, 0]) / (4 * w),
                (r[1, 0] - r[0, 1]) / (4 * w),
            ]
        )
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(max(0.0, 1 + r[i, i] - r[j, j] - r[k, k])) * 2
    q = np.zeros(4)
    q[0] = (r[k, j] - r[j, k]) / s
    q[1 + i] = s / 4
    q[1 + j] = (r[j, i] + r[i, j]) / s
    q[1 + k] = (r[k, i] + r[i, k]) / s
    return q


def _holes(b: _Builder, t: Terrain, half: float) -> None:
    ys = t.at_y if len(t.at_y) == len(t.at_x) else t.at_y * len(t.at_x)
    r = t.size / 2
    holes = [(x - r, x + r, y - r, y + r) for x, y in zip(t.at_x, ys, strict=True)]
    # Cut the square [-half, half]^2 on every hole edge; each solid cell row is merged
    # into as few boxes as possible (a few boxes, a few contacts).
    xs = sorted({-half, half, *(v for h in holes for v in h[:2] if -half < v < half)})
    yv = sorted({-half, half, *(v for h in holes for v in h[2:] if -half < v < half)})
    b.plane(-t.depth, half)
    for y0, y1 in zip(yv, yv[1:], strict=False):
        run = None
        for x0, x1 in zip(xs, xs[1:], strict=False):
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            solid = not any(h[0] < cx < h[1] and h[2] < cy < h[3] for h in holes)
            if solid:
                run = (run[0], x1) if run else (x0, x1)
            elif run:
                b.box_xy(run[0], run[1], y0, y1, 0.0, -t.depth, material="ground")
                run = None
        if run:
            b.box_xy(run[0], run[1], y0, y1, 0.0, -t.depth, material="ground")


def rough_heights(t: Terrain, start_xy=(0.0, 0.0)) -> tuple[np.ndarray, float, float]:
    """(heights (n, n) in [0, 1], patch side m, cell m) of a rough terrain, from its seed.

    Gaussian-filtered white noise (feature size `scale`), scaled to the full [0, 1]
    range (so `amplitude` is peak to peak), faded to the lowest level over the last
    tenth of the patch so it has no cliff at its border, and flattened to mid height
    within `clear_radius` of the start (where the patch is centred).
    """
    res = max(t.resolution, t.extent / MAX_HFIELD_CELLS)
    n = int(round(t.extent / res)) + 1
    side = (n - 1) * res
    rng = np.random.default_rng(t.seed)
    noise = rng.standard_normal((n, n))
    f = np.fft.fftfreq(n, d=res)
    fx, fy = np.meshgrid(f, f, indexing="xy")
    sigma = t.scale / 2
    kernel = np.exp(-2 * (math.pi * sigma) ** 2 * (fx * fx + fy * fy))
    h = np.real(np.fft.ifft2(np.fft.fft2(noise) * kernel))
    h = (h - h.min()) / max(np.ptp(h), 1e-12)
    coords = (np.arange(n) * res) - side / 2
    gx, gy = np.meshgrid(coords, coords, indexing="xy")  # rows along y, columns along x
    edge = np.minimum(side / 2 - np.abs(gx), side / 2 - np.abs(gy)) / (0.1 * side / 2)
    h *= np.clip(edge, 0.0, 1.0)
    if t.clear_radius > 0:
        rho = np.hypot(gx, gy)
        w = np.clip((rho - t.clear_radius) / max(t.scale, res), 0.0, 1.0)
        h = 0.5 * (1 - w) + h * w
    return h.astype(np.float32), side, res
