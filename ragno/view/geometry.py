"""Drawing geometry of the robot, pure numpy: frames, link segments, feet, support polygon.

Shared by the live view (`ragno.view.draw`, rerun) and the derived Foxglove channels
(`ragno.view.foxglove_scene`: the recorder, `ragno foxglove`), so all show the same robot.
Everything comes from `ragno.robot.geometry` and `ragno.robot.kinematics`; nothing here
knows about messages.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.robot.geometry import LEG_NAMES, ROBOT, SIDES, leg_base_transforms
from ragno.robot.kinematics import body_transform, mdh_transforms, rpy_matrix
from ragno.robot.stability import center_of_mass, polygon_margin, support_polygon

WORLD, BODY, CAMERA = "world", "body", "camera"
LINK_NAMES = ("coxa", "femur", "tibia", "foot")  # MD-H frames 1..4 of a leg
_BASES = leg_base_transforms()


def base_frame(leg: int) -> str:
    return f"{LEG_NAMES[leg]}_base"


def link_frame(leg: int, j: int) -> str:
    """Name of MD-H frame j+1 of a leg (j = 0 coxa .. 3 foot)."""
    return f"{LEG_NAMES[leg]}_{LINK_NAMES[j]}"


def quat_xyzw(r) -> np.ndarray:
    """(4,) unit quaternion (x, y, z, w) of a 3x3 rotation matrix (Shepperd's method)."""
    m = np.asarray(r, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def quats_xyzw(r) -> np.ndarray:
    """(..., 4) quaternions (x, y, z, w) of rotations (..., 3, 3), batched Shepperd."""
    r = np.asarray(r, dtype=float)
    m = r.reshape(-1, 3, 3)
    d0, d1, d2 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    # The four classic branches, each exact where its square root is largest.
    sq = (
        np.sqrt(
            np.maximum(
                np.stack(
                    [1 + d0 + d1 + d2, 1 + d0 - d1 - d2, 1 - d0 + d1 - d2, 1 - d0 - d1 + d2], -1
                ),
                1e-300,
            )
        )
        * 2
    )  # 4w 4x 4y 4z
    a, b = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0]
    c, e = m[:, 1, 0] - m[:, 0, 1], m[:, 0, 1] + m[:, 1, 0]
    f, g = m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    cand = np.stack(
        [
            np.stack([a / sq[:, 0], b / sq[:, 0], c / sq[:, 0], sq[:, 0] / 4], -1),
            np.stack([sq[:, 1] / 4, e / sq[:, 1], f / sq[:, 1], a / sq[:, 1]], -1),
            np.stack([e / sq[:, 2], sq[:, 2] / 4, g / sq[:, 2], b / sq[:, 2]], -1),
            np.stack([f / sq[:, 3], g / sq[:, 3], sq[:, 3] / 4, c / sq[:, 3]], -1),
        ],
        1,
    )
    pick = np.argmax(np.stack([d0 + d1 + d2, d0, d1, d2], -1), -1)
    q = cand[np.arange(len(m)), pick]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return q.reshape(r.shape[:-2] + (4,))


def quat_z_to(direction) -> np.ndarray:
    """(4,) quaternion (x, y, z, w) turning +z onto `direction` (capsule axes are +z)."""
    d = np.asarray(direction, dtype=float)
    n = np.linalg.norm(d)
    if n < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    d = d / n
    c = d[2]  # cos of the angle between z and d
    axis = np.array([-d[1], d[0], 0.0])  # z x d
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0]) if c > 0 else np.array([1.0, 0.0, 0.0, 0.0])
    half = math.atan2(s, c) / 2
    axis = axis / s * math.sin(half)
    return np.array([axis[0], axis[1], axis[2], math.cos(half)])


def pose6(x, y, z, roll, pitch, yaw) -> np.ndarray:
    return np.array([x, y, z, roll, pitch, yaw], dtype=float)


def body_tf(pose) -> tuple[np.ndarray, np.ndarray]:
    """(translation (3,), quaternion xyzw (4,)) of world <- body for a pose (6,)."""
    t = body_transform(pose)
    return t[:3, 3].copy(), quat_xyzw(t[:3, :3])


_LEFT = np.array([i for i, s in enumerate(SIDES) if s == "left"])
_RIGHT = np.array([i for i, s in enumerate(SIDES) if s == "right"])


def leg_chain(q18) -> np.ndarray:
    """(6, 4, 4, 4): per leg the MD-H link transforms A_1..A_4 (frame j <- frame j+1).

    Two batched calls (one per side) instead of one per leg: the drawing runs at 50 Hz.
    """
    q = np.asarray(q18, dtype=float).reshape(6, 3)
    out = np.empty((6, 4, 4, 4))
    out[_LEFT] = mdh_transforms(q[_LEFT], "left")
    out[_RIGHT] = mdh_transforms(q[_RIGHT], "right")
    return out


def leg_link_transforms(q18, chain=None) -> list[tuple[str, str, np.ndarray]]:
    """(parent, child, 4x4) for every leg: body <- base, base <- coxa <- femur <- tibia <- foot."""
    a = leg_chain(q18) if chain is None else chain
    out = []
    for i in range(6):
        out.append((BODY, base_frame(i), _BASES[i]))
        parent = base_frame(i)
        for j in range(4):
            child = link_frame(i, j)
            out.append((parent, child, a[i, j]))
            parent = child
    return out


def camera_transform() -> np.ndarray:
    """4x4 body <- camera (x forward along the optical axis, y left, z up)."""
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(ROBOT.camera.rpy)
    t[:3, 3] = ROBOT.camera.position
    return t


def legs_body(q18, chain=None) -> np.ndarray:
    """(6, 4, 3) hip-yaw, hip-pitch, knee and foot points of every leg in the body frame.

    The origins of MD-H frames 1..4 (= `ragno.robot.stability.leg_points`).
    """
    a = leg_chain(q18) if chain is None else chain
    cum = np.empty_like(a)
    cum[:, 0] = _BASES @ a[:, 0]
    for j in range(1, 4):
        cum[:, j] = cum[:, j - 1] @ a[:, j]
    return cum[:, :, :3, 3]


def to_world(pose, points) -> np.ndarray:
    """Body-frame points (..., 3) -> world for a body pose (6,)."""
    t = body_transform(pose)
    return np.asarray(points, dtype=float) @ t[:3, :3].T + t[:3, 3]


def capsules(q18, pts=None) -> dict[str, np.ndarray]:
    """Link capsules of all legs in the body frame: starts (18, 3), directions, lengths, radii.

    Order leg-major (3*leg + link): coxa, femur, tibia of each leg.
    """
    pts = legs_body(q18) if pts is None else pts
    starts = pts[:, :3, :].reshape(18, 3)
    vec = (pts[:, 1:, :] - pts[:, :3, :]).reshape(18, 3)
    lengths = np.linalg.norm(vec, axis=-1)
    radii = np.tile(np.asarray(ROBOT.link_radius, dtype=float), 6)
    return {"starts": starts, "vectors": vec, "lengths": lengths, "radii": radii}


def support_polygon_world(pose, q18, contact, pts=None) -> np.ndarray:
    """(k, 3) closed loop (first point repeated) of the contact feet's hull, world frame.

    The height is each hull vertex's own foot height, so the polygon lies on the ground
    the feet stand on (slopes, steps). Fewer than 3 contact feet: the contact feet only.
    """
    feet = to_world(pose, (legs_body(q18) if pts is None else pts)[:, 3, :])
    c = np.asarray(contact, dtype=bool)
    hull = support_polygon(feet, c)
    if len(hull) == 0:
        return np.zeros((0, 3))
    cf = feet[c]
    z = [cf[np.argmin(np.linalg.norm(cf[:, :2] - p, axis=1)), 2] for p in hull]
    loop = np.column_stack([hull, z])
    return np.vstack([loop, loop[:1]]) if len(loop) >= 3 else loop


def com_and_margin(pose, q18, contact) -> tuple[np.ndarray, float]:
    """World CoM (3,) and the static stability margin, m (-inf with < 3 contacts)."""
    com = center_of_mass(np.asarray(q18, dtype=float), pose)
    feet = to_world(pose, legs_body(q18)[:, 3, :])
    return com, float(polygon_margin(com, feet, np.asarray(contact, dtype=bool)))


def foot_colors(contact, blocked=None) -> np.ndarray:
    """(6, 4) RGBA uint8 per foot: green on the ground, grey in the air, red when blocked."""
    out = np.tile(np.array([150, 150, 150, 255], dtype=np.uint8), (6, 1))
    if contact is not None:
        out[np.asarray(contact, dtype=bool)] = (40, 200, 60, 255)
    if blocked is not None and len(blocked) == 6:
        out[np.asarray(blocked, dtype=bool)] = (230, 40, 40, 255)
    return out
