"""The recorder over real Zenoh: none dropped at rate or in a burst, kill -9 recovery, schemas."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import zenoh
from conftest import wait_until
from ragno.services.recorder.session import key_exprs, without_overlaps
from ragno.services.recorder.writer import Recorder

from ragno.msgs import (
    BodyPose,
    Clock,
    CompressedImage,
    FootContacts,
    GaitPhase,
    Imu,
    JointState,
    LegPhase,
    Log,
    keys,
)
from ragno.record import mcap_io
from ragno.robot.kinematics import standing_body_pose, standing_joints
from ragno.runtime import codec

RATE_KEYS = (
    keys.STATE_JOINTS,
    keys.STATE_CONTACTS,
    keys.STATE_IMU,
    keys.TRUTH_POSE,
    keys.SIM_CLOCK,
    keys.GAIT_PHASE,
)


def jpeg(width: int = 320, height: int = 240, seed: int = 0) -> bytes:
    import cv2

    rng = np.random.default_rng(seed)
    x = np.linspace(0, 255, width, dtype=np.float32)
    img = np.dstack([np.tile(x, (height, 1))] * 3) + rng.normal(0, 20, (height, width, 3))
    ok, buf = cv2.imencode(".jpg", np.clip(img, 0, 255).astype(np.uint8))
    assert ok
    return buf.tobytes()


def stack_message(spec, t: float, seq: int, image: bytes = b""):
    """A valid message of `spec` stamped at stack time t (a walking robot's state)."""
    q = standing_joints() + 0.05 * math.sin(2 * math.pi * t)
    pose = standing_body_pose() + np.array([0.05 * t, 0, 0, 0, 0, 0.1 * t])
    contact = [bool((i + int(t * 2)) % 2) or i < 3 for i in range(6)]
    msg = {
        keys.STATE_JOINTS: lambda: JointState(
            position=list(q), velocity=[0.0] * 18, blocked=[False] * 6
        ),
        keys.STATE_CONTACTS: lambda: FootContacts(contact=contact, force=[1.0] * 6),
        keys.STATE_IMU: lambda: Imu(accel_x=0.1 * math.sin(t), gyro_z=0.1, roll=0.01),
        keys.TRUTH_POSE: lambda: BodyPose(
            x=pose[0], y=pose[1], z=pose[2], yaw=pose[5], source="ground_truth"
        ),
        keys.STATE_ODOM: lambda: BodyPose(
            x=pose[0] * 0.98, y=pose[1], z=pose[2], yaw=pose[5], source="odometry"
        ),
        keys.SIM_CLOCK: lambda: Clock(sim_time=t, tick=seq),
        keys.GAIT_PHASE: lambda: GaitPhase(
            legs=[LegPhase(swing=not c) for c in contact], stability_margin=0.03
        ),
        keys.CAMERA_IMAGE: lambda: CompressedImage(format="jpeg", data=image, frame_id="camera"),
    }[spec]()
    if spec is keys.CAMERA_IMAGE:
        msg.timestamp.FromNanoseconds(int(t * 1e9))
    else:
        msg.header.stamp.FromNanoseconds(int(t * 1e9))
        msg.header.seq = seq
    return msg


def qos(spec, block: bool = False) -> dict:
    """The registry's QoS; `block`: reliable and blocking instead (no transport loss)."""
    q = spec.qos
    return {
        "congestion_control": zenoh.CongestionControl.BLOCK
        if block or q.congestion == "block"
        else zenoh.CongestionControl.DROP,
        "reliability": zenoh.Reliability.RELIABLE
        if block or q.reliability == "reliable"
        else zenoh.Reliability.BEST_EFFORT,
        "express": q.express,
    }


def publishers(zsession, robot, specs, block=False, health=None):
    """Publishers with the registry's QoS, once the recorder demonstrably receives.

    Matching status alone is not enough on a busy machine: while peers are still
    connecting, the first samples can go nowhere. So probe an unregistered key until the
    recorder's health counts a raw message (`health`: list filled by recorder_health).
    """
    pubs = {s: zsession.declare_publisher(s.expr(robot), **qos(s, block)) for s in specs}
    assert wait_until(lambda: all(bool(p.matching_status) for p in pubs.values()), 10), (
        "the recorder's subscriber never matched"
    )
    if health is not None:
        probe = zsession.declare_publisher(f"ragno/{robot}/test/probe")

        def arrived() -> bool:
            probe.put(b"probe")
            return bool(health) and health[-1].stats.get("raw", 0) > 0

        assert wait_until(arrived, 10, 0.05), "no probe reached the recorder"
        probe.undeclare()
    return pubs


def publish_stack(
    pubs,
    robot,
    seconds: float,
    rate_hz: float = 50.0,
    image_every: int = 5,
    t_sent: list | None = None,
) -> dict[str, int]:
    """The sim's and gait's traffic at their rates; returns messages sent per key."""
    sent: dict[str, int] = {}
    image = jpeg()
    n = int(seconds * rate_hz)
    t0 = time.monotonic()
    for i in range(n):
        t = i / rate_hz
        for spec, pub in pubs.items():
            if spec is keys.CAMERA_IMAGE and i % image_every:
                continue
            pub.put(stack_message(spec, t, i + 1, image).SerializeToString())
            key = spec.expr(robot)
            sent[key] = sent.get(key, 0) + 1
            if t_sent is not None:
                t_sent.append((time.monotonic(), key))
        delay = t0 + (i + 1) / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return sent


def recorder_health(zsession, robot):
    seen: list = []
    sub = zsession.declare_subscriber(
        keys.HEALTH.expr(robot, "recorder"),
        lambda s: seen.append(codec.decode(keys.HEALTH, s.payload.to_bytes())),
    )
    return seen, sub


def test_records_stack_rates_without_loss(start_service, zsession, robot_name, tmp_path):
    out = tmp_path / "session.mcap"
    health, hsub = recorder_health(zsession, robot_name)
    svc = start_service("record", "--out", str(out))
    # Reliable + blocking: with the registry's drop-on-congestion (and best-effort camera)
    # a stalled link on this loaded 2-core machine loses ~0-1 % of samples at the
    # *publisher*, for any subscriber; that is the QoS doing its job, not the recorder.
    # The recorder counts such losses from header.seq jumps (seq_gaps); here it must
    # record every message sent.
    pubs = publishers(
        zsession, robot_name, RATE_KEYS + (keys.CAMERA_IMAGE,), block=True, health=health
    )
    log_pub = zsession.declare_publisher(keys.LOG.expr(robot_name, "sim"))
    log_pub.put(Log(level=2, message="hello from the sim", name="sim").SerializeToString())
    sent = publish_stack(pubs, robot_name, 5.0)
    assert sent[keys.CAMERA_IMAGE.expr(robot_name)] == 50
    assert wait_until(lambda: health[-1].stats.get("messages", 0) >= sum(sent.values()), 5)
    rc, took = svc.terminate(10)
    assert rc == 0, svc.output()
    hsub.undeclare()

    scan = mcap_io.McapScan(out)
    msgs = list(scan.messages())
    res = scan.result
    assert not res.truncated and res.bad_chunks == 0
    for key, n in sent.items():
        missing = sorted(set(range(1, n + 1)) - {m.sequence for m in msgs if m.topic == key})
        assert res.per_topic.get(key) == n, (key, n, res.per_topic.get(key), missing)
    assert res.per_topic[keys.LOG.expr(robot_name, "sim")] == 1
    end = scan.metadata["ragno.recorder.end"]
    assert end["dropped"] == "0" and end["malformed"] == "0" and end["seq_gaps"] == "0"
    assert scan.metadata["ragno.recording"]["robot"] == robot_name
    # Health says the same, live.
    stats = health[-1].stats
    assert stats["dropped"] == 0 and stats["messages_per_s"] > 0 and stats["bytes"] > 0

    # Schemas are self-contained: a class built from the file alone parses the bytes.
    for m in msgs:
        if m.topic == keys.CAMERA_IMAGE.expr(robot_name):
            assert m.schema_name == "foxglove.CompressedImage" and m.encoding == "protobuf"
            cls = mcap_io.class_from_schema(m.schema_name, m.schema_data)
            img = cls.FromString(m.data)
            assert img.format == "jpeg" and img.data[:2] == b"\xff\xd8"
            assert m.publish_time == img.timestamp.ToNanoseconds()
            break
    else:
        raise AssertionError("no image recorded")
    joints = [m for m in msgs if m.topic == keys.STATE_JOINTS.expr(robot_name)]
    assert joints[3].publish_time == int(3 / 50 * 1e9)  # the stamp, sim time
    assert joints[3].sequence == 4
    assert abs(joints[3].log_time - time.time_ns()) < 60e9  # receive time, wall clock
    assert all(a.log_time <= b.log_time for a, b in zip(joints, joints[1:], strict=False))
    # Derived channels for Foxglove / rerun.
    assert res.types["/tf"] == "foxglove.FrameTransforms"
    assert res.types["/body_pose"] == "foxglove.PoseInFrame"
    assert res.per_topic["/scene"] > 80  # 25 Hz for 5 s
    print(
        f"\nrecorded {res.messages} messages, {out.stat().st_size / 1e6:.2f} MB, "
        f"recorder health: {dict(stats)}"
    )


def test_burst_of_small_messages(start_service, zsession, robot_name, tmp_path):
    out = tmp_path / "burst.mcap"
    health, hsub = recorder_health(zsession, robot_name)
    svc = start_service("record", "--out", str(out), "--keys", "sim/**,health/recorder,test/**")
    pub = publishers(zsession, robot_name, (keys.SIM_CLOCK,), block=True, health=health)[
        keys.SIM_CLOCK
    ]
    n = 5000
    payloads = [
        stack_message(keys.SIM_CLOCK, i * 1e-3, i + 1).SerializeToString() for i in range(n)
    ]
    t0 = time.monotonic()
    for p in payloads:
        pub.put(p)
    took = time.monotonic() - t0
    assert wait_until(
        lambda: (
            health
            and health[-1].stats.get("messages", 0) >= n
            and health[-1].stats.get("queued", 1) == 0
        ),
        10,
    ), svc.output()
    time.sleep(0.3)
    rc, _ = svc.terminate(10)
    assert rc == 0, svc.output()
    hsub.undeclare()
    res = mcap_io.McapScan(out).scan()
    assert res.per_topic[keys.SIM_CLOCK.expr(robot_name)] == n
    assert not any(t.startswith("/") for t in res.per_topic)  # no derived inputs here
    print(f"\nburst: {n} messages published in {took:.3f} s ({n / took:.0f}/s), all recorded")


def test_kill9_loses_at_most_the_last_second(start_service, zsession, robot_name, tmp_path):
    out = tmp_path / "killed.mcap"
    health, hsub = recorder_health(zsession, robot_name)
    svc = start_service("record", "--out", str(out))
    pubs = publishers(zsession, robot_name, RATE_KEYS, block=True, health=health)
    t_sent: list = []
    seconds = 4.0
    publish_stack(pubs, robot_name, seconds, t_sent=t_sent)
    os.killpg(svc.proc.pid, signal.SIGKILL)
    svc.proc.wait(5)
    t_kill = time.monotonic()
    hsub.undeclare()

    scan = mcap_io.McapScan(out)
    res = scan.scan()
    assert res.truncated
    sent_keys = {s.expr(robot_name) for s in RATE_KEYS}
    recovered = sum(n for k, n in res.per_topic.items() if k in sent_keys)
    early = sum(1 for t, _ in t_sent if t <= t_kill - 1.0 - 0.2)  # older than the flush period
    assert recovered >= early, (recovered, early, len(t_sent))
    fixed = tmp_path / "fixed.mcap"
    mcap_io.recover(out, fixed)
    from mcap.reader import make_reader

    with open(fixed, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count >= recovered
    lost = len(t_sent) - recovered
    print(
        f"\nkill -9 after {len(t_sent)} messages in {seconds} s: {recovered} recovered, "
        f"lost {lost} (the last {lost / 300:.2f} s at 300 msg/s)"
    )


def _synthetic_recording(path, robot, seconds=1.0, rate=50.0):
    """An in-process recording through the recorder's own write path (no Zenoh)."""
    rec = Recorder(mcap_io.McapWriter(path, chunk_size=64 * 1024)).start()
    image = jpeg()
    t0 = time.time_ns()
    for i in range(int(seconds * rate)):
        t = i / rate
        for spec in RATE_KEYS + (keys.CAMERA_IMAGE,):
            if spec is keys.CAMERA_IMAGE and i % 5:
                continue
            rec.put(
                spec.expr(robot),
                stack_message(spec, t, i + 1, image).SerializeToString(),
                t0 + int(t * 1e9),
            )
    rec.put(f"ragno/{robot}/custom/thing", b"\x00raw bytes", t0)
    rec.put(keys.HEALTH.expr(robot, "sim"), b"\xff\xfe not protobuf", t0)
    rec.stop()
    return rec


def test_registry_mapping_raw_and_malformed(tmp_path):
    assert mcap_io.spec_for_key("ragno/r1/health/gait") is keys.HEALTH
    assert mcap_io.spec_for_key("ragno/r1/log/sim") is keys.LOG
    assert mcap_io.spec_for_key("ragno/r1/camera/image") is keys.CAMERA_IMAGE
    assert mcap_io.spec_for_key("ragno/r1/health/a/b") is None
    assert mcap_io.spec_for_key("ragno/r1/alive/sim") is None  # liveliness, not data
    assert mcap_io.spec_for_key("other/r1/state/joints") is None
    assert mcap_io.rewrite_robot("ragno/a/state/imu", "b") == "ragno/b/state/imu"
    assert key_exprs("", "r1") == ["ragno/r1/**"]
    assert key_exprs("state/**, ragno/r2/cmd/*", "r1") == ["ragno/r1/state/**", "ragno/r2/cmd/*"]
    assert without_overlaps(["ragno/r1/**", "ragno/r1/state/*", "ragno/r1/**"]) == ["ragno/r1/**"]

    rec = _synthetic_recording(tmp_path / "a.mcap", "r1")
    assert rec.raw == 1 and rec.malformed == 1 and rec.dropped == 0
    res = mcap_io.McapScan(tmp_path / "a.mcap").scan()
    assert res.types["ragno/r1/custom/thing"] is None  # raw, schema-less channel
    assert res.per_topic["ragno/r1/health/sim"] == 1  # garbage recorded as is

    skip = Recorder(mcap_io.McapWriter(tmp_path / "b.mcap"), raw_unknown=False).start()
    skip.put("ragno/r1/custom/thing", b"x")
    skip.stop()
    assert skip.skipped == 1
    assert "ragno/r1/custom/thing" not in mcap_io.McapScan(tmp_path / "b.mcap").scan().per_topic


def test_rerun_reads_recordings(tmp_path, robot_name):
    import rerun as rr

    path = tmp_path / "session.mcap"
    _synthetic_recording(path, robot_name)
    found: dict[str, set[str]] = {}
    for chunk in rr.chunk.McapReader(path).stream():
        found.setdefault(chunk.entity_path, set()).update(chunk.to_record_batch().schema.names)
    image = f"/ragno/{robot_name}/camera/image"
    assert "EncodedImage:blob" in found[image]
    assert {"Transform3D:child_frame", "Transform3D:translation"} <= found["/tf"]
    assert "InstancePoses3D:translations" in found["/body_pose"]
    assert "message_log_time" in found[f"/ragno/{robot_name}/state/joints"]

    # The CLI path users take: rerun mcap convert -> .rrd, read back.
    rrd = tmp_path / "session.rrd"
    exe = os.path.join(os.path.dirname(sys.executable), "rerun")
    proc = subprocess.run(
        [exe, "mcap", "convert", str(path), "-o", str(rrd)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    paths = {c.entity_path for c in rr.chunk.RrdReader(rrd).stream()}
    assert {image, "/tf", "/body_pose"} <= paths

    # A file cut mid-chunk (a crash) still converts with --recover / recover=True.
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.7)])
    ours = mcap_io.McapScan(cut).scan()
    assert ours.truncated and ours.messages > 0
    theirs = sum(
        c.num_rows
        for c in rr.chunk.McapReader(cut, recover=True).stream()
        if c.entity_path == image and not c.is_static
    )
    assert theirs == ours.per_topic.get(image[1:], 0)


def test_callback_path_is_thread_safe(tmp_path, threads=4):
    """Zenoh calls back from several threads: every message is counted exactly once."""
    rec = Recorder(mcap_io.McapWriter(tmp_path / "t.mcap"), derived=False).start()
    per = 5000
    data = stack_message(keys.SIM_CLOCK, 0.0, 1).SerializeToString()

    def feed(k: int) -> None:
        for _ in range(per):
            rec.put(f"ragno/r1/sim/clock{k}", data)

    ts = [threading.Thread(target=feed, args=(k,)) for k in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    rec.stop()
    assert rec.written == threads * per and rec.dropped == 0


def test_write_failure_is_reported_not_hidden():
    """Disk full: the writer thread reports it (the service then stops, exit 1)."""
    import io

    class Full(io.BytesIO):
        def write(self, b):
            if self.tell() + len(b) > 4096:
                raise OSError(28, "No space left on device")
            return super().write(b)

    errors: list = []
    rec = Recorder(mcap_io.McapWriter(Full(), chunk_size=1024), on_error=errors.append).start()
    for i in range(200):
        rec.put(keys.SIM_CLOCK.expr("r1"), stack_message(keys.SIM_CLOCK, i, i).SerializeToString())
    assert wait_until(lambda: errors, 5)
    rec.stop()
    assert isinstance(rec.error, OSError) and "No space" in str(errors[0])
