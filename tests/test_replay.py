"""`ragno replay` over real Zenoh: the recorded bytes on the (rewritten) keys, recorded timing."""

from __future__ import annotations

import json
import threading
import time

from conftest import wait_until
from test_recorder import RATE_KEYS, jpeg, stack_message

from ragno.msgs import Health, Log, keys
from ragno.record import mcap_io
from ragno.record.replay import KeyFilter

SECONDS, RATE = 1.0, 50.0


def make_recording(path, robot: str) -> dict[str, list[tuple[int, bytes]]]:
    """A recording as the recorder writes it: 6 keys at 50 Hz, camera at 10 Hz, extras."""
    expected: dict[str, list[tuple[int, bytes]]] = {}
    image = jpeg()
    t0 = time.time_ns()
    with mcap_io.McapWriter(path, chunk_size=64 * 1024) as w:
        w.add_metadata("ragno.recording", {"robot": robot})
        for i in range(int(SECONDS * RATE)):
            t = i / RATE
            log_ns = t0 + int(t * 1e9)
            for spec in RATE_KEYS + (keys.CAMERA_IMAGE,):
                if spec is keys.CAMERA_IMAGE and i % 5:
                    continue
                msg = stack_message(spec, t, i + 1, image)
                w.write_message(spec.expr(robot), msg, log_ns, int(t * 1e9))
                expected.setdefault(spec.template, []).append((log_ns, msg.SerializeToString()))
            if i % 10 == 0:
                w.write_message("/tf", stack_message(keys.STATE_JOINTS, t, 1), log_ns)
        h = Health(service="sim", state=Health.STATE_OK)
        h.header.stamp.FromNanoseconds(1)
        w.write_message(keys.HEALTH.expr(robot, "sim"), h, t0)
        w.write_message(keys.LOG.expr(robot, "sim"), Log(message="x"), t0)
    return expected


def collect(zsession, robot: str):
    got: list[tuple[float, str, bytes]] = []
    lock = threading.Lock()

    def on(sample) -> None:
        with lock:
            got.append((time.monotonic(), str(sample.key_expr), sample.payload.to_bytes()))

    sub = zsession.declare_subscriber(f"ragno/{robot}/**", on)
    return got, sub


# --block: the registry's drop-on-congestion QoS (state keys) loses ~0.1-1 % of samples
# at the publisher on this loaded 2-core machine, for any subscriber (see test_recorder).
# These tests check that replay sends every byte, so they ask for blocking publishers.


def test_replay_original_timing_on_rewritten_keys(start_service, zsession, robot_name, tmp_path):
    path = tmp_path / "rec.mcap"
    expected = make_recording(path, "recorded")
    got, sub = collect(zsession, robot_name)
    svc = start_service(
        "replay",
        str(path),
        "--robot",
        robot_name,
        "--wait-subscribers",
        "10",
        "--block",
        "--json",
        "--quiet",
    )
    assert wait_until(lambda: svc.proc.poll() is not None, 20), svc.output()
    assert svc.proc.returncode == 0, svc.output()
    time.sleep(0.2)
    sub.undeclare()
    data = [g for g in got if "/health/" not in g[1] and "/log/" not in g[1]]
    for rel, msgs in expected.items():
        key = f"ragno/{robot_name}/{rel}"
        mine = [d for _, k, d in data if k == key]
        want = [b for _, b in msgs]
        missing = [i for i, b in enumerate(want) if b not in mine]
        assert mine == want, (key, len(mine), len(want), missing)  # same bytes, same order
    assert not any(k.startswith("/") or "/recorded/" in k for _, k, _ in got)
    assert not any(k.endswith("/health/sim") or k.endswith("/log/sim") for _, k, _ in got)
    # Original timing: the stream spans the recording's 0.98 s, and the gaps follow it.
    joints = [t for t, k, _ in data if k.endswith("/state/joints")]
    span = joints[-1] - joints[0]
    assert 0.85 < span < 1.3, span
    mid = joints[25] - joints[0]
    assert abs(mid - 0.5) < 0.1, mid
    out = svc.output()
    summary = json.loads(out[out.index("{") : out.rindex("}") + 1])
    assert summary["messages"] == sum(len(v) for v in expected.values())
    assert summary["recorded_robot"] == "recorded" and summary["robot"] == robot_name


def test_replay_speed_filter_and_loop(start_service, zsession, robot_name, tmp_path):
    path = tmp_path / "rec.mcap"
    make_recording(path, robot_name)
    got, sub = collect(zsession, robot_name)
    svc = start_service(
        "replay",
        str(path),
        "--speed",
        "4",
        "--keys",
        "state/**",
        "--wait-subscribers",
        "10",
        "--block",
    )
    assert wait_until(lambda: svc.proc.poll() is not None, 20), svc.output()
    assert svc.proc.returncode == 0, svc.output()
    time.sleep(0.2)
    data = [g for g in got if "/health/" not in g[1] and "/log/" not in g[1]]
    assert {k.split("/", 2)[2] for _, k, _ in data} == {
        "state/joints",
        "state/contacts",
        "state/imu",
    }
    joints = [t for t, k, _ in data if k.endswith("/state/joints")]
    assert len(joints) == 50
    assert 0.18 < joints[-1] - joints[0] < 0.45  # 0.98 s / 4
    assert "replayed 150 messages on 3 keys" in svc.output()

    # As fast as possible, looping, until SIGTERM: a clean stop.
    got.clear()
    svc = start_service("replay", str(path), "--as-fast-as-possible", "--loop", "--quiet")
    assert wait_until(lambda: sum(k.endswith("/state/joints") for _, k, _ in got) > 500, 20), (
        svc.output()
    )
    rc, took = svc.terminate(5)
    assert rc == 0 and took < 2.0, svc.output()
    assert "passes" in svc.output()
    sub.undeclare()


def test_key_filter():
    keep = KeyFilter("state/**,ragno/other/cmd/*", "r1", with_health_log=False)
    assert keep("ragno/r1/state/joints") and keep("ragno/other/cmd/joints")
    assert not keep("ragno/r1/camera/image")
    assert not keep("/tf")
    everything = KeyFilter(None, "r1", with_health_log=False)
    assert everything("ragno/r1/camera/image") and everything("ragno/r1/custom/raw")
    assert not everything("ragno/r1/health/sim") and not everything("ragno/r1/log/gait")
    assert KeyFilter(None, "r1", with_health_log=True)("ragno/r1/health/sim")
