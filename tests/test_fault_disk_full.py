"""Faults (issue 16): the recorder's disk fills (a 256 KiB tmpfs mounted for the test) while
the stack walks: a clear error, the MCAP readable up to that point, the robot walking on.
Figures in docs/reliability.md."""

from __future__ import annotations

import shutil
import subprocess
import time

import pytest
from conftest import REPO, wait_until
from local_stack import Watch, free_port, router_client, stack_env

from ragno.launch.launcher import Stack
from ragno.msgs import VelocityCommand, keys
from ragno.record import mcap_io
from ragno.runtime import codec

DISK = "256k"  # the tmpfs: a few seconds of uncompressed recording


@pytest.fixture
def small_disk(tmp_path):
    """A tmpfs of DISK bytes (mount needs root: `make test` runs as root)."""
    if shutil.which("mount") is None:
        pytest.skip("mount (util-linux) is not installed")
    d = tmp_path / "disk"
    d.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={DISK}", "tmpfs", str(d)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, f"cannot mount a tmpfs (root needed): {r.stderr}"
    yield d
    subprocess.run(["umount", "-l", str(d)], check=False)


@pytest.mark.slow
def test_the_recorders_disk_fills_while_the_robot_walks(tmp_path, robot_name, small_disk):
    port = free_port()
    out = small_disk / "rec.mcap"
    env = {
        **stack_env(robot_name, port),
        "RAGNO_RECORDER_OUT": str(out),
        "RAGNO_RECORDER_COMPRESSION": "none",
        "RAGNO_RECORDER_FLUSH_S": "0.2",
        "RAGNO_RECORDER_CHUNK_MB": "0.1",
    }
    w = Watch()
    with (
        open(tmp_path / "stack.log", "w") as log,
        Stack(
            REPO / "compose.yaml",
            services=["sim", "gait", "recorder"],
            profiles=["sim", "record"],
            env=env,
            out=log,
        ) as stack,
    ):
        s = router_client(port)
        try:
            sub = s.declare_subscriber(
                keys.TRUTH_POSE.expr(robot_name),
                lambda m: w.on_pose(codec.decode(keys.TRUTH_POSE, m.payload.to_bytes())),
            )
            vel = s.declare_publisher(keys.CMD_VELOCITY.expr(robot_name))
            cmd = VelocityCommand(vx=0.1)
            cmd.header.seq = 1
            t0 = time.monotonic()
            vel.put(codec.encode(cmd))
            assert wait_until(lambda: w.pose is not None, 30), stack.tail("sim")
            x0 = w.x()
            # the disk fills: the recorder says so and stops
            assert wait_until(
                lambda: any("No space left" in line for line in stack.tail("recorder")), 60
            ), stack.tail("recorder")
            t_full = time.monotonic() - t0
            x_full = w.x()
            assert wait_until(lambda: w.x() - x_full > 0.05, 30), stack.tail("gait")
            sub.undeclare()
        finally:
            s.close()
        tail = "\n".join(stack.tail("recorder"))
    # the file holds what was written before: readable up to its last complete chunk
    scan = mcap_io.McapScan(out)
    n = sum(1 for _ in scan.messages())
    print(
        f"\ndisk full after {t_full:.1f} s; {out.stat().st_size} bytes, {n} messages readable "
        f"(truncated={scan.result.truncated}); walked {w.x() - x0:.3f} m meanwhile"
    )
    assert n > 100 and scan.result.bad_chunks == 0
    assert f"writing {out} failed" in tail or "No space left" in tail
    assert w.x() - x0 > 0.05
