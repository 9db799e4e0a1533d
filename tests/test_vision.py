"""Vision: ground-plane geometry, detection on a synthetic frame, and on the sim's real camera."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import wait_until
from ragno.services.vision.detect import DetectParams, detect
from ragno.services.vision.frames import camera_model

from ragno.cli.params import alive
from ragno.msgs import keys
from ragno.robot.geometry import ROBOT
from ragno.runtime import codec


def _render(cam, wall_at: float, wall_cols: tuple[int, int] | None):
    """A checkered ground plane seen by `cam`, with a uniform wall `wall_at` m ahead."""
    img = np.zeros((cam.height, cam.width, 3), np.uint8)
    img[:] = (230, 200, 150)  # sky
    rows = np.arange(cam.height, dtype=float)
    d = cam.row_distance(rows)
    for r in range(cam.height):
        if not np.isfinite(d[r]):
            continue
        for c in range(cam.width):
            b = cam.col_bearing(np.array([float(c)]))[0]
            gx, gy = d[r], d[r] * math.tan(b)
            tone = 120 if (int(gx / 0.2) + int(gy / 0.2 + 100)) % 2 else 150
            img[r, c] = (tone, tone, tone + 5)
    if wall_cols:
        r0 = int(np.argmin(np.abs(np.where(np.isfinite(d), d, 1e9) - wall_at)))
        img[: r0 + 1, wall_cols[0] : wall_cols[1]] = (40, 90, 160)
    return img


def test_row_distance_matches_the_mount():
    cam = camera_model(320, 240)
    # The optical axis meets the ground at h / tan(pitch).
    centre = cam.row_distance(np.array([cam.height / 2 - 0.5]))[0]
    assert abs(centre - cam.height_m / math.tan(cam.pitch)) < 1e-9
    assert not np.isfinite(cam.row_distance(np.array([0.0]))[0])  # above the horizon


def test_detects_a_wall_at_its_distance_and_bearing():
    cam = camera_model(160, 120)
    img = _render(cam, 0.35, (100, 150))  # right of centre
    found, free_bearing, _ = detect(img, cam, DetectParams())
    assert len(found) == 1
    ob = found[0]
    assert abs((ob.x - cam.x_offset) - 0.35) < 0.35 * 0.08
    assert ob.bearing < 0 and ob.y < 0
    assert free_bearing > 0  # the free side is the left


def test_free_ground_has_no_obstacles():
    cam = camera_model(160, 120)
    found, free_bearing, free = detect(_render(cam, 0, None), cam, DetectParams())
    assert found == [] and free.min() == DetectParams().max_range
    assert abs(free_bearing) < 0.05


def test_sim_camera_sees_the_step(start_service, zsession, robot_name, tmp_path):
    """The real MuJoCo camera, rendered offscreen, in front of the 0.4 m step."""
    sim = start_service(
        "sim",
        "--scenario",
        "scenarios/steps.yaml",
        "--camera",
        "--camera-width",
        "160",
        "--camera-height",
        "120",
    )
    vis = start_service("vision")
    assert wait_until(lambda: {"sim", "vision"} <= set(alive(zsession, robot_name, 0.5)), 30), (
        sim.output() + vis.output()
    )
    got = []
    sub = zsession.declare_subscriber(
        keys.OBSTACLES.expr(robot_name),
        lambda s: got.append(codec.decode(keys.OBSTACLES, s.payload.to_bytes())),
    )
    assert wait_until(lambda: any(m.obstacles for m in got), 30), sim.output() + vis.output()
    last = [m for m in got if m.obstacles][-1]
    ob = last.obstacles[0]
    assert abs(ob.x - 0.40) < 0.05 and abs(ob.bearing) < 0.15, ob
    # The free-space edge, column by column: the step's face straight ahead, 0.4 m away.
    mid = len(last.edge_x) // 2
    assert len(last.edge_x) == 160 and last.edge_hit[mid], last
    assert abs(last.edge_x[mid] - 0.40) < 0.05 and abs(last.edge_y[mid]) < 0.02
    assert 0.0 < last.near_range < 0.2
    sub.undeclare()
    assert vis.terminate()[0] == 0
    assert sim.terminate()[0] == 0


def test_the_floor_memory_keeps_a_tone_the_strip_no_longer_shows():
    """On one square of a checkerboard the strip shows one tone; the other stays floor."""
    from ragno.services.vision.detect import FLOOR_MEMORY_FRAMES, FloorMemory, floor_mask

    p = DetectParams()
    img = np.full((120, 160, 3), (90, 100, 110), np.uint8)  # dark floor everywhere
    img[40:90] = (160, 170, 180)  # a band of the light tone, above the strip
    assert floor_mask(img, p)[60].any()  # alone, the light tone is an obstacle
    mem = FloorMemory(p.threshold / 2)
    both = img.copy()
    both[110:, :80] = (160, 170, 180)  # an earlier frame's strip showed both tones
    floor_mask(both, p, mem)
    assert not floor_mask(img, p, mem)[60].any()
    for _ in range(FLOOR_MEMORY_FRAMES):
        floor_mask(img, p, mem)
    assert floor_mask(img, p, mem)[60].any()  # forgotten once unseen for long


# Body poses (x, y, yaw, z, roll, pitch) of a lockstep 1-minute walk with turns on the flat
# checkered floor (`ragno bench vision --walks flat_turns`) at frames where the vision
# reported an obstacle on empty ground: the far floor, a mix of the two tones, was neither.
FALSE_POSITIVE_POSES = (
    (0.525, -0.3866, -1.80748, 0.07274, 0.00462, 0.00646),  # 10.2 s, after the first turn
    (0.55763, -0.60924, -0.0159, 0.07308, -0.00358, 0.01898),  # 15.2 s
    (1.09655, -0.62602, -0.43358, 0.0728, 0.00686, -0.01626),  # 19.3 s, turning
    (1.42936, -1.7529, -1.82993, 0.07302, -0.00262, 0.00028),  # 39.0 s
    (1.86596, -2.48321, -0.76286, 0.07285, -0.00155, -0.00141),  # 55.4 s, turning
)


def _sim_frame(poses, terrain: str | None = None):
    """The sim's front camera (160x120, JPEG 80 as the sim sends it) at body poses
    (x, y, yaw, z, roll, pitch), over flat ground or `terrain` (a scenario's, YAML)."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    import cv2
    import mujoco

    from ragno.robot.kinematics import rpy_matrix
    from ragno.scenario import parse_scenario
    from ragno.twin.engine import SimEngine

    ground = f"terrain: {terrain}\n" if terrain else ""
    e = SimEngine(parse_scenario(f"name: fp\n{ground}duration: 10\n"))
    r = mujoco.Renderer(e.m, height=120, width=160)
    d = mujoco.MjData(e.m)
    d.qpos[:] = e.d.qpos
    try:
        for x, y, yaw, z, roll, pitch in poses:
            d.qpos[0:3] = x, y, z
            mujoco.mju_mat2Quat(d.qpos[3:7], rpy_matrix(np.array([roll, pitch, yaw])).ravel())
            mujoco.mj_kinematics(e.m, d)
            mujoco.mj_camlight(e.m, d)
            r.update_scene(d, camera="front")
            ok, jpg = cv2.imencode(".jpg", r.render()[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 80])
            yield cv2.imdecode(jpg, cv2.IMREAD_COLOR)
    finally:
        r.close()


def test_the_far_checkered_floor_is_no_obstacle_on_the_sims_frames():
    """Frames of the walk where the far floor was taken for an obstacle (with the nearest
    tone alone as the floor model, each of these frames had one or three): none now."""
    cam = camera_model(160, 120)
    for pose, img in zip(FALSE_POSITIVE_POSES, _sim_frame(FALSE_POSITIVE_POSES), strict=True):
        found, _, free = detect(img, cam, DetectParams())
        assert found == [], (pose, [(o.distance, math.degrees(o.bearing)) for o in found])
        assert free.min() == DetectParams().max_range


def test_a_blend_of_the_floor_tones_is_floor_and_another_colour_is_not():
    from ragno.services.vision.detect import floor_distance

    tones = np.array([[110.0, 129.0, 134.0], [150.0, 129.0, 136.0]], np.float32)
    lab = np.array([[[130.0, 129.0, 135.0], [113.0, 181.0, 169.0], [207.0, 129.0, 119.0]]])
    d = floor_distance(lab.astype(np.float32), tones)
    assert d[0, 0] < 1.0  # the far checkerboard: the tones' average
    assert d[0, 1] > 50.0  # a red box
    assert d[0, 2] > 50.0  # the sky
    assert np.min(np.linalg.norm(lab[0, 0] - tones, axis=1)) > DetectParams().threshold


def _box_frame(box: dict):
    """The standing robot's camera frame (160x120, JPEG 80) with one box in the world."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    import cv2
    import mujoco

    from ragno.scenario import parse_scenario
    from ragno.twin.engine import SimEngine

    obs = "{kind: box, " + ", ".join(f"{k}: {v}" for k, v in box.items()) + "}"
    e = SimEngine(parse_scenario(f"name: box\nobstacles:\n  - {obs}\nduration: 10\n"))
    for _ in range(25):  # settle, as bench/bench_vision.py does
        e.step()
    r = mujoco.Renderer(e.m, height=120, width=160)
    try:
        mujoco.mj_camlight(e.m, e.d)
        r.update_scene(e.d, camera="front")
        ok, jpg = cv2.imencode(".jpg", r.render()[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 80])
    finally:
        r.close()
    return cv2.imdecode(jpg, cv2.IMREAD_COLOR)


def test_a_turned_box_and_a_narrow_far_one_at_their_distance():
    """Boxes the detection measured worst (a 30-deg turned 0.1 m box at 1.25 m: 7.3 % long,
    at 0.6 m 12 deg aside: 7 % short) or missed (0.1 m wide at 1.5 m): within 5 % now.
    Truth: the nearest point of the box's footprint to the body origin."""
    cam = camera_model(160, 120)
    boxes = (
        {"x": 1.3, "y": 0.0, "size_x": 0.1, "size_y": 0.3, "yaw_deg": 30.0},
        {"x": 0.6358, "y": 0.1351, "size_x": 0.1, "size_y": 0.3, "yaw_deg": 30.0},
        {"x": 1.65, "y": 0.0, "size_x": 0.3, "size_y": 0.1, "yaw_deg": 0.0},
    )
    for box in boxes:
        c, s = math.cos(math.radians(box["yaw_deg"])), math.sin(math.radians(box["yaw_deg"]))
        pts = []
        for u in np.linspace(-0.5, 0.5, 101):
            for v in (-0.5, 0.5):
                for a, b in (
                    (u * box["size_x"], v * box["size_y"]),
                    (v * box["size_x"], u * box["size_y"]),
                ):
                    pts.append((box["x"] + c * a - s * b, box["y"] + s * a + c * b))
        truth = float(np.min(np.hypot(*np.array(pts).T)))
        found, _, _ = detect(_box_frame({**box, "height": 0.15}), cam, DetectParams())
        assert len(found) == 1, (box, found)
        err = (found[0].distance - truth) / truth
        assert abs(err) < 0.05, (box, f"{100 * err:+.1f} %")


def _slope_frames(angle_deg: float, xs, z: float, yaw: float | None = None):
    """The sim's front camera on a slope (up along +x for a positive angle) through the
    origin, the body level (as the leveling holds it) at height z above the slope's
    surface under it, at x in xs (facing up or down the slope, or `yaw`: y = x then)."""
    terrain = f"{{kind: slope, angle_deg: {abs(angle_deg)}, axis: x}}"
    across = yaw is not None
    if yaw is None:
        yaw = 0.0 if angle_deg >= 0 else math.pi  # walking down: face -x
    slope = math.tan(math.radians(abs(angle_deg)))
    points = [(0.3, x) if across else (x, 0.0) for x in xs]
    poses = [(px, py, yaw, px * slope + z, 0.0, 0.0) for px, py in points]
    return _sim_frame(poses, terrain)


@pytest.mark.parametrize("angle_deg", [10.0, -10.0])
def test_on_a_slope_with_the_body_level_the_feet_floor_sees_no_obstacle(angle_deg):
    """Up and down a 10 deg slope with the body leveled, walking on (the floor's tones kept
    from frame to frame, as the service does): going down, the level-floor model takes the
    sky above the slope's horizon, which the camera sees 5 deg down at the floor where the
    model says 15, for obstacles at ~0.6 m; the floor of the stance feet (the slope's
    plane under the body, tilted against it) sees none, up or down. Up the slope at the
    origin the sun's shadow map over the model's whole extent speckled the floor (shadow
    acne, ragno/twin/model.py): an obstacle at 0.74 m there before the map was narrowed."""
    from ragno.services.vision.detect import FloorMemory, detect_frame

    from ragno.nav.vo import Ground

    a = math.radians(angle_deg)
    z = ROBOT.body_height
    ground = Ground(z * math.cos(a), 0.0, a)  # the plane's distance, its tilt to the body
    p = DetectParams()
    feet, level = FloorMemory(p.threshold / 2), FloorMemory(p.threshold / 2)
    xs = np.arange(-0.4, 1.0, 0.1) * math.copysign(1.0, angle_deg)
    found_level = 0
    for x, img in zip(xs, _slope_frames(angle_deg, xs, z), strict=True):
        found = detect_frame(img, camera_model(160, 120, ground), p, feet).detections
        assert found == [], (x, [(o.distance, math.degrees(o.bearing)) for o in found])
        found_level += len(detect_frame(img, camera_model(160, 120), p, level).detections)
    if angle_deg < 0:
        assert found_level >= len(xs) // 2  # the cause, shown


def test_the_feet_floor_of_a_standing_robot_is_the_level_model():
    from ragno.nav.vo import Ground

    assert camera_model(160, 120, Ground(ROBOT.body_height)) == camera_model(160, 120)


@pytest.mark.parametrize("yaw_deg", [90.0, -90.0])
def test_across_a_slope_the_frame_turned_level_sees_no_obstacle(yaw_deg):
    """Facing across a 10 deg slope, the body leveled: the floor rolls 10 deg against the
    camera. The frame turned by that roll (frames.level_roll) shows no obstacle; unturned,
    the low side's sky and far floor fall at floor distances (obstacles in most frames)."""
    from ragno.services.vision.detect import FloorMemory, detect_frame
    from ragno.services.vision.frames import level_roll

    from ragno.nav.vo import Ground

    a, yaw = math.radians(10.0), math.radians(yaw_deg)
    # the slope's normal (rising along +x) in the body frame of a body turned by yaw
    normal = np.array([-math.sin(a) * math.cos(yaw), math.sin(a) * math.sin(yaw), math.cos(a)])
    ground = Ground(
        ROBOT.body_height * math.cos(a),
        math.atan2(normal[1], normal[2]),
        math.asin(-normal[0]),
    )
    assert abs(math.degrees(ground.roll)) == pytest.approx(10.0, abs=1e-6)
    p, cam = DetectParams(), camera_model(160, 120, ground)
    turned, unturned = FloorMemory(p.threshold / 2), FloorMemory(p.threshold / 2)
    ys = np.arange(-0.5, 0.9, 0.1) * math.copysign(1.0, yaw_deg)
    found_unturned = 0
    frames = _slope_frames(10.0, ys, ROBOT.body_height, yaw)
    for k, (y, img) in enumerate(zip(ys, frames, strict=True)):
        found = detect_frame(level_roll(img, ground), cam, p, turned).detections
        found_unturned += len(detect_frame(img, cam, p, unturned).detections)
        if k < 2:
            continue  # the floor memory's cold start: the first strip shows one tone only
        assert found == [], (y, [(o.distance, math.degrees(o.bearing)) for o in found])
    assert found_unturned >= len(ys) // 2
