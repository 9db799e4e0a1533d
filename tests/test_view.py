"""The live view: pure drawing functions; `ragno view --save` over Zenoh, read from the .rrd."""

from __future__ import annotations

import math
import time

import numpy as np
import rerun as rr
from conftest import wait_until
from test_recorder import jpeg, publishers, stack_message

from ragno.cli.params import alive
from ragno.msgs import JointState, Log, keys
from ragno.robot.kinematics import body_transform, feet_body, standing_body_pose, standing_joints
from ragno.view import geometry as geo
from ragno.view.draw import ViewModel, leg_capsules, static_scene
from ragno.view.live import split_connect


def test_geometry_matches_kinematics():
    q = standing_joints()
    pts = geo.legs_body(q)
    assert np.allclose(pts[:, 3, :], feet_body(q), atol=1e-9)  # capsule ends = FK feet
    c = geo.capsules(q)
    assert np.allclose(c["starts"] + c["vectors"], pts[:, 1:, :].reshape(18, 3))
    for v in c["vectors"]:  # +z rotated by the capsule quaternion = link
        x, y, z, w = geo.quat_z_to(v)
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        assert np.allclose(r @ [0, 0, 1], v / np.linalg.norm(v), atol=1e-9)
    pose = standing_body_pose()
    t, qt = geo.body_tf(pose)
    assert np.allclose(t, body_transform(pose)[:3, 3]) and np.isclose(np.linalg.norm(qt), 1)
    # Chaining the /tf links reproduces the foot points.
    tf = {child: (parent, m) for parent, child, m in geo.leg_link_transforms(q)}
    m, frame = np.eye(4), "rr_foot"
    while frame in tf:
        parent, a = tf[frame]
        m, frame = a @ m, parent
    assert frame == geo.BODY and np.allclose(m[:3, 3], feet_body(q)[5], atol=1e-9)
    loop = geo.support_polygon_world(pose, q, np.ones(6, bool))
    assert len(loop) == 7 and np.allclose(loop[0], loop[-1])
    com, margin = geo.com_and_margin(pose, q, np.ones(6, bool))
    assert margin > 0.03 and abs(com[0]) < 0.02
    assert geo.com_and_margin(pose, q, [True, True] + [False] * 4)[1] == -math.inf


def test_view_model_draws():
    vm = ViewModel(max_3d_hz=30.0)
    paths = {d.path for d in static_scene()}
    assert {"world", "world/robot/body", "plots/joints/lf"} <= paths
    for i in range(10):
        t = i / 50
        for spec in (keys.TRUTH_POSE, keys.STATE_CONTACTS, keys.STATE_JOINTS, keys.STATE_IMU):
            for d in vm.handle(spec, stack_message(spec, t, i + 1)):
                paths.add(d.path)
    assert {
        "world/robot",
        "world/robot/legs",
        "world/robot/feet",
        "world/support_polygon",
        "world/com",
        "world/path/truth/0",
        "plots/joints/rr",
        "plots/imu/accel",
        "plots/stability/margin",
    } <= paths
    # 3D redraws are rate limited on the stamps: 10 joint states at 50 Hz, 5 drawn at 30 Hz.
    vm2 = ViewModel(max_3d_hz=30.0)
    n3d = sum(
        any(
            d.path == "world/robot/legs"
            for d in vm2.handle(keys.STATE_JOINTS, stack_message(keys.STATE_JOINTS, i / 50, i))
        )
        for i in range(10)
    )
    assert n3d == 5
    img = vm.handle(keys.CAMERA_IMAGE, stack_message(keys.CAMERA_IMAGE, 0.1, 1, jpeg()))
    assert img[0].path == "world/robot/camera/image" and len(img) == 1  # 320x240: no new pinhole
    small = stack_message(keys.CAMERA_IMAGE, 0.2, 2, jpeg(160, 120))
    assert [d.static for d in vm.handle(keys.CAMERA_IMAGE, small)] == [False, True]
    log = vm.handle(keys.LOG, Log(message="hi", level=3), service="gait")
    assert log[0].path == "logs/gait"
    blocked = leg_capsules(standing_joints(), [True] + [False] * 5)
    assert blocked is not None
    # A long walk is logged in pieces: 500 points -> pieces 0, 1, 2.
    vm3, pieces = ViewModel(), set()
    for i in range(500):
        m = stack_message(keys.TRUTH_POSE, 0.0, i)
        m.x = i * 0.01
        pieces |= {d.path for d in vm3.handle(keys.TRUTH_POSE, m) if "path" in d.path}
    assert pieces == {"world/path/truth/0", "world/path/truth/1", "world/path/truth/2"}
    assert split_connect(["tcp/1.2.3.4:7447", "rerun+http://h:9876/proxy"]) == (
        ["rerun+http://h:9876/proxy"],
        ["tcp/1.2.3.4:7447"],
    )


def test_view_saves_rrd_over_zenoh(start_service, zsession, robot_name, tmp_path):
    rrd = tmp_path / "view.rrd"
    svc = start_service("view", "--save", str(rrd), "--duration", "4")
    assert wait_until(lambda: "viewer" in alive(zsession, robot_name, 0.3), 15), svc.output()
    specs = (
        keys.STATE_JOINTS,
        keys.STATE_CONTACTS,
        keys.STATE_IMU,
        keys.TRUTH_POSE,
        keys.CAMERA_IMAGE,
        keys.GAIT_PHASE,
    )
    pubs = publishers(zsession, robot_name, specs, block=True)
    image = jpeg()
    for i in range(40):
        t = i / 50
        for spec, pub in pubs.items():
            if spec is keys.CAMERA_IMAGE and i % 5:
                continue
            pub.put(stack_message(spec, t, i + 1, image).SerializeToString())
        time.sleep(0.02)
    bad = JointState(position=[0.0] * 5)  # rejected by the viewer's Node, no crash
    bad.header.seq = 1
    pubs[keys.STATE_JOINTS].put(bad.SerializeToString())
    assert wait_until(lambda: svc.proc.poll() is not None, 15), svc.output()
    assert svc.proc.returncode == 0, svc.output()

    found: dict[str, set[str]] = {}
    timelines: set[str] = set()
    for chunk in rr.chunk.RrdReader(rrd).stream():
        found.setdefault(chunk.entity_path, set()).update(chunk.to_record_batch().schema.names)
        timelines.update(chunk.timeline_names)
    for path, component in (
        ("/world/robot/legs", "Capsules3D:lengths"),
        ("/world/robot/feet", "Points3D:positions"),
        ("/world/robot", "Transform3D:translation"),
        ("/world/support_polygon", "LineStrips3D:strips"),
        ("/world/path/truth/0", "LineStrips3D:strips"),
        ("/world/robot/camera/image", "EncodedImage:blob"),
        ("/world/robot/camera/image", "Pinhole:image_from_camera"),
        ("/plots/joints/lf", "Scalars:scalars"),
        ("/plots/imu/accel", "Scalars:scalars"),
        ("/plots/stability/margin", "Scalars:scalars"),
    ):
        assert component in found.get(path, set()), (path, sorted(found.get(path, ())))
    assert "stack_time" in timelines


def test_view_draws_the_planners_map():
    from ragno.msgs import OccupancyGrid

    occ = bytes([255, 0, 200, 250, 255, 10])  # 3 x 2: two occupied cells, one climbable
    grid = OccupancyGrid(
        resolution=0.05, width=3, height=2, origin_x=1.0, origin_y=-1.0, occupancy=occ
    )
    grid.climbable = bytes([0, 0, 0, 1, 0, 0])
    (d,) = ViewModel().handle(keys.MAP, grid)
    assert d.path == "world/map"
    pos = d.archetype.positions.as_arrow_array().to_pylist()
    assert [tuple(round(v, 3) for v in p[:2]) for p in pos] == [(1.125, -0.975), (1.025, -0.925)]
