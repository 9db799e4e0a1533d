"""`ragno foxglove`: keys as Foxglove channels with schemas; the Teleop panel's Twist drives.

Over real processes: the service on real Zenoh, a WebSocket client speaking the Foxglove
protocol (tests/foxglove_client.py, subprotocol foxglove.sdk.v1) and, for teleop, the
MuJoCo sim and the gait service walking the robot.
"""

from __future__ import annotations

import math
import socket
import threading
import time

import cv2
import numpy as np
import pytest
from conftest import wait_until
from foxglove_client import SUBPROTOCOL, FoxgloveClient, schema_bytes, twist
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from ragno.services.foxglove.channels import key_exprs
from ragno.services.foxglove.teleop import (
    Teleop,
    TeleopLimits,
    TwistError,
    limit,
    parse_twist,
)

from ragno.config import ConfigError
from ragno.msgs import (
    BodyPose,
    Clock,
    CompressedImage,
    FootContacts,
    FrameTransforms,
    JointState,
    keys,
)
from ragno.record.mcap_io import class_from_schema
from ragno.robot.geometry import ROBOT
from ragno.runtime import codec

TWIST = "geometry_msgs/Twist"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ------------------------------------------------------------------ the Twist, strictly
def test_parse_twist_reads_the_teleop_panels_message():
    assert parse_twist(twist(0.1, -0.05, 0.3)) == (0.1, -0.05, 0.3)
    assert parse_twist(b'{"linear": {"x": 1}}') == (1.0, 0.0, 0.0)  # missing fields are 0


@pytest.mark.parametrize(
    "data, reason",
    [
        (b"not json", "not JSON"),
        (b"\xff\xfe", "not JSON"),
        (b"[1, 2, 3]", "not list"),
        (b'{"linear": [1, 0, 0]}', "linear is list"),
        (b'{"linear": {"x": "fast"}}', "not a number"),
        (b'{"linear": {"x": true}}', "not a number"),
        (b'{"linear": {"x": NaN}}', "not finite"),
        (b'{"angular": {"z": Infinity}}', "not finite"),
        (b'{"linear": {"x": 0.1}, "speed": 3}', "unknown fields"),
        (b'{"linear": {"x": 0.1, "pad": "' + b"x" * 5000 + b'"}}', "too long"),
    ],
)
def test_malformed_twists_are_refused_with_the_reason(data, reason):
    with pytest.raises(TwistError, match=reason):
        parse_twist(data)


def test_limit_scales_speed_keeping_direction_and_clips_yaw():
    vx, vy, wz = limit(1.0, 1.0, -5.0, max_speed=0.15, max_yaw_rate=0.6)
    assert math.hypot(vx, vy) == pytest.approx(0.15) and vx == pytest.approx(vy)
    assert wz == -0.6
    assert limit(0.05, 0.0, 0.1, 0.15, 0.6) == (0.05, 0.0, 0.1)


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _teleop(**kw):
    sent, warnings, clock = [], [], FakeClock()
    t = Teleop(TeleopLimits(**kw), lambda *v: sent.append(v), warnings.append, clock)
    return t, sent, warnings, clock


def test_teleop_stops_the_robot_after_the_timeout():
    t, sent, _, clock = _teleop(timeout_s=0.5)
    t.advertise(1, 7, "/cmd_vel", TWIST, "json")
    t.message(1, 7, twist(1.0, 0.0, 0.2))
    assert sent == [(0.15, 0.0, 0.2)] and t.driving
    clock.t = 0.4
    assert not t.check() and sent[-1] != (0.0, 0.0, 0.0)
    clock.t = 0.51
    assert t.check() and sent[-1] == (0.0, 0.0, 0.0) and not t.driving
    clock.t = 2.0
    assert not t.check() and len(sent) == 2  # one stop, not one a tick


def test_unadvertise_of_the_driving_channel_stops_at_once():
    t, sent, _, _ = _teleop()
    t.advertise(1, 7, "/cmd_vel", TWIST, "json")
    t.advertise(2, 1, "/cmd_vel", "geometry_msgs/msg/Twist", "json")
    t.message(1, 7, twist(0.1))
    t.unadvertise(2, 1)  # another client leaving changes nothing
    assert sent == [(0.1, 0.0, 0.0)]
    t.unadvertise(1, 7)
    assert sent[-1] == (0.0, 0.0, 0.0)


def test_other_topics_schemas_and_malformed_messages_never_send():
    t, sent, warnings, clock = _teleop()
    t.advertise(1, 1, "/other", TWIST, "json")
    t.advertise(1, 2, "/cmd_vel", "std_msgs/String", "json")
    t.advertise(1, 3, "/cmd_vel", TWIST, "cdr")
    for cid in (1, 2, 3, 9):
        t.message(1, cid, twist(0.1))
    assert sent == [] and len(warnings) == 3
    assert "ignored" in warnings[0] and "refused" in warnings[1] and "cdr" in warnings[2]
    t.advertise(1, 4, "/cmd_vel", TWIST, "json")
    t.message(1, 4, b'{"linear": {"x": NaN}}')
    t.message(1, 4, b"{")  # said once a second, counted always
    assert sent == [] and t.rejected == 2 and len(warnings) == 4
    clock.t = 1.5
    t.message(1, 4, b"[]")
    assert t.rejected == 3 and len(warnings) == 5


def test_keys_option_is_relative_absolute_and_without_overlaps():
    assert key_exprs("", "r") == ["ragno/r/**"]
    assert key_exprs("state/**, state/joints,truth/pose,state/**", "r") == [
        "ragno/r/state/**",
        "ragno/r/truth/pose",
    ]
    assert key_exprs("ragno/other/state/joints", "r") == ["ragno/other/state/joints"]
    with pytest.raises(ConfigError, match="--keys 'a//b'"):
        key_exprs("a//b", "r")


# ------------------------------------------------------------------ the service
def _jpeg() -> bytes:
    img = np.zeros((48, 64, 3), np.uint8)
    img[:, :32] = (0, 120, 255)
    return cv2.imencode(".jpg", img)[1].tobytes()


def _stamped(msg, seq: int, t: float):
    if "header" in msg.DESCRIPTOR.fields_by_name:
        msg.header.seq = seq
        msg.header.stamp.FromNanoseconds(int(t * 1e9))
    else:
        msg.timestamp.FromNanoseconds(int(t * 1e9))
    return msg


def _robot_messages(i: int, t: float) -> list:
    return [
        (keys.STATE_JOINTS, _stamped(JointState(position=[0.0] * 18), i, t)),
        (keys.STATE_CONTACTS, _stamped(FootContacts(contact=[True] * 6), i, t)),
        (keys.TRUTH_POSE, _stamped(BodyPose(x=0.01 * i, z=ROBOT.body_height), i, t)),
        (keys.SIM_CLOCK, _stamped(Clock(sim_time=t, tick=i), i, t)),
    ]


def _publish_robot(zsession, robot, stop: threading.Event, t0: float = 100.0) -> None:
    pubs = {}
    i = 0
    while not stop.is_set():
        i += 1
        t = t0 + i * 0.02
        msgs = _robot_messages(i, t)
        if i % 5 == 0:
            msgs.append(
                (keys.CAMERA_IMAGE, _stamped(CompressedImage(format="jpeg", data=_jpeg()), i, t))
            )
        for spec, msg in msgs:
            key = spec.expr(robot)
            pub = pubs.get(key) or pubs.setdefault(key, zsession.declare_publisher(key))
            pub.put(msg.SerializeToString())
        stop.wait(0.02)


def test_keys_are_channels_with_schemas_and_subscriptions_decode(
    start_service, zsession, robot_name
):
    port = _free_port()
    svc = start_service("foxglove", "--port", str(port))
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    stop = threading.Event()
    feeder = threading.Thread(target=_publish_robot, args=(zsession, robot_name, stop))
    feeder.start()
    try:
        assert client.ws.subprotocol == SUBPROTOCOL
        assert wait_until(lambda: client.server_info is not None, 5), svc.output()
        assert {"time", "clientPublish"} <= set(client.server_info["capabilities"])
        wanted = {
            keys.STATE_JOINTS.expr(robot_name): "ragno.JointState",
            keys.TRUTH_POSE.expr(robot_name): "ragno.BodyPose",
            keys.CAMERA_IMAGE.expr(robot_name): "foxglove.CompressedImage",
            keys.LOG.expr(robot_name, "foxglove"): "foxglove.Log",
            "/tf": "foxglove.FrameTransforms",
            "/body_pose": "foxglove.PoseInFrame",
            "/scene": "foxglove.SceneUpdate",
        }
        assert wait_until(lambda: set(wanted) <= client.topics(), 10), (
            client.topics(),
            svc.output(),
        )
        for topic, type_name in wanted.items():
            ch = client.channel(topic)
            assert (ch["encoding"], ch["schemaEncoding"]) == ("protobuf", "protobuf")
            assert ch["schemaName"] == type_name
            files = {f.name for f in FileDescriptorSet.FromString(schema_bytes(ch)).file}
            assert files, topic
        for topic in wanted:
            client.subscribe(topic)
        joints_key = keys.STATE_JOINTS.expr(robot_name)
        assert wait_until(
            lambda: all(len(client.received(t)) >= 3 for t in list(wanted)[:3] + ["/tf"]), 10
        ), {t: len(client.received(t)) for t in wanted}
        # Decoded from the advertised schema alone, as the app does.
        ch = client.channel(joints_key)
        cls = class_from_schema(ch["schemaName"], schema_bytes(ch))
        _, log_time, data = client.received(joints_key)[-1]
        js = cls.FromString(data)
        assert len(js.position) == 18 and js.header.seq > 0
        # Received on the stack's clock (to the last sim/clock, 20 ms here), not the wall's.
        assert abs(log_time - js.header.stamp.ToNanoseconds()) <= 0.1e9, log_time
        img_ch = client.channel(keys.CAMERA_IMAGE.expr(robot_name))
        img = class_from_schema(img_ch["schemaName"], schema_bytes(img_ch)).FromString(
            client.received(keys.CAMERA_IMAGE.expr(robot_name))[-1][2]
        )
        assert cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_COLOR).shape == (
            48,
            64,
            3,
        )
        tf_ch = client.channel("/tf")
        tf = class_from_schema(tf_ch["schemaName"], schema_bytes(tf_ch)).FromString(
            client.received("/tf")[-1][2]
        )
        frames = {(t.parent_frame_id, t.child_frame_id) for t in tf.transforms}
        # Either the body in the world (truth/pose) or the legs' links (state/joints).
        assert ("world", "body") in frames or ("lf_tibia", "lf_foot") in frames, frames
        # The app's clock is the stack's: sim time (t0 = 100 s here), not the wall clock.
        assert wait_until(lambda: client.server_time_ns is not None, 3)
        assert 100e9 < client.server_time_ns < 1000e9
    finally:
        stop.set()
        feeder.join()
        client.close()
    assert svc.terminate()[0] == 0


def test_taken_port_is_a_clear_error(start_service):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        svc = start_service("foxglove", "--port", str(port))
        assert svc.proc.wait(20) == 2
    assert f"cannot serve Foxglove on 127.0.0.1:{port}" in svc.output()


# ------------------------------------------------------------------ teleop on the stack
class Robot:
    """Truth poses and velocity commands as the test sees them on Zenoh."""

    def __init__(self, zsession, robot):
        self.lock = threading.Lock()
        self.poses: list[tuple[float, float, float]] = []  # (monotonic, x, yaw)
        self.cmds: list[tuple[float, float, float, float]] = []  # (monotonic, vx, vy, wz)
        self.subs = [
            zsession.declare_subscriber(keys.TRUTH_POSE.expr(robot), self._pose),
            zsession.declare_subscriber(keys.CMD_VELOCITY.expr(robot), self._cmd),
        ]

    def _pose(self, s) -> None:
        m = codec.decode(keys.TRUTH_POSE, s.payload.to_bytes())
        with self.lock:
            self.poses.append((time.monotonic(), m.x, m.yaw))

    def _cmd(self, s) -> None:
        m = codec.decode(keys.CMD_VELOCITY, s.payload.to_bytes())
        with self.lock:
            self.cmds.append((time.monotonic(), m.vx, m.vy, m.wz))

    def x(self) -> float:
        with self.lock:
            return self.poses[-1][1] if self.poses else float("nan")

    def x_at(self, t: float) -> float:
        with self.lock:
            return min(self.poses, key=lambda p: abs(p[0] - t))[1]


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_teleop_twist_walks_the_sim_and_silence_stops_it(start_service, zsession, robot_name, mode):
    port = _free_port()
    timeout_s = 0.5  # wall seconds: a person's hand, in either time mode
    time_flag = "--lockstep" if mode == "lockstep" else "--no-lockstep"
    camera = mode == "realtime"  # the Image panel's feed, rendered once (10 Hz) in real time
    sim = start_service("sim", time_flag, env={"RAGNO_SIM_CAMERA": str(camera).lower()})
    gait = start_service("gait", time_flag)
    fox = start_service("foxglove", "--port", str(port), "--timeout-s", str(timeout_s))
    robot = Robot(zsession, robot_name)
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    try:
        assert wait_until(lambda: len(robot.poses) > 20, 30), sim.output()[-2000:]
        # What the 3D panel draws, from the real sim: the transforms and the scene.
        assert wait_until(lambda: {"/tf", "/scene"} <= client.topics(), 5)
        client.subscribe("/tf")
        client.subscribe("/scene")
        image_key = keys.CAMERA_IMAGE.expr(robot_name)
        if camera:
            assert wait_until(lambda: client.channel(image_key) is not None, 10)
            client.subscribe(image_key)
        cid = client.advertise("/cmd_vel", TWIST)
        assert wait_until(lambda: "clientPublish" in client.server_info["capabilities"], 5)
        x0, t_start = robot.x(), time.monotonic()
        # The Teleop panel at 10 Hz, "up" pressed (1 m/s asked, limited to --max-speed),
        # with a malformed message in the middle that must not reach the gait.
        while time.monotonic() - t_start < 4.0:
            client.publish(cid, twist(1.0, 0.0, 0.0))
            t_last = time.monotonic()  # CLOCK_MONOTONIC: the same clock in every process
            if abs(t_last - t_start - 2.0) < 0.05:
                client.publish(cid, b'{"linear": {"x": NaN}}')
            time.sleep(0.1)
        walked = robot.x() - x0
        assert walked > 0.15, (walked, gait.output()[-2000:], fox.output()[-2000:])
        assert wait_until(lambda: robot.cmds and robot.cmds[-1][1:] == (0.0, 0.0, 0.0), 3)
        # The stop comes timeout_s after the last Twist (+ the 50 ms check and delivery).
        assert timeout_s <= robot.cmds[-1][0] - t_last < timeout_s + 0.5
        # Every command the gait got: the limited Twist or the stop, nothing else.
        assert {c[1:] for c in robot.cmds} == {(0.15, 0.0, 0.0), (0.0, 0.0, 0.0)}
        # The robot stops: it decelerates for a moment, then stands.
        time.sleep(2.0)
        t = time.monotonic()
        time.sleep(1.0)
        assert abs(robot.x_at(time.monotonic()) - robot.x_at(t)) < 0.005
        assert any("not finite" in s.get("message", "") for s in client.statuses)
        assert "teleop: no Twist for 0.5 s, stopped" in fox.output()
        frames = {
            (t.parent_frame_id, t.child_frame_id)
            for _, _, data in client.received("/tf")
            for t in FrameTransforms.FromString(data).transforms
        }
        assert {("world", "body"), ("lf_tibia", "lf_foot"), ("body", "camera")} <= frames
        scene = SceneUpdate.FromString(client.received("/scene")[-1][2])
        assert {e.id for e in scene.entities} == {"robot", "support_polygon"}
        if camera:
            img = CompressedImage.FromString(client.received(image_key)[-1][2])
            assert img.format == "jpeg"
            assert cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_COLOR) is not None
    finally:
        client.close()
    for svc in (fox, gait, sim):
        assert svc.terminate()[0] == 0, svc.output()[-2000:]


def test_help_names_the_defaults():
    import subprocess

    from conftest import RAGNO

    out = subprocess.run([RAGNO, "foxglove", "--help"], capture_output=True, text=True).stdout
    out = " ".join(out.split())  # argparse wraps lines
    assert "default 8765" in out and "default '/cmd_vel'" in out and "default 1.5" in out


def test_compose_profile_foxglove_serves_locally_and_in_docker():
    from conftest import RAGNO, REPO

    from ragno.launch import compose

    env = {"RAGNO_FOXGLOVE_PORT": "8765", "RAGNO_FOXGLOVE_HOST": "127.0.0.1"}
    project = compose.load(REPO / "compose.yaml", env)
    assert "foxglove" not in project.select(["sim"]).services
    svc = project.select(["sim", "foxglove"]).services["foxglove"]
    assert svc.argv == [RAGNO, "foxglove", "--host", "127.0.0.1", "--port", "8765"]
    assert svc.compose_command == ["ragno", "foxglove", "--host", "0.0.0.0"]
    assert svc.healthcheck.argv == (RAGNO, "params", "foxglove", "--ping")
