"""Faults (issue 16) between the robot's host (router, sim; netns A) and the control host
(gait; netns B): a 2 s partition (the veth of B goes down mid-walk: the robot holds on its
servo watchdog and resumes once the link is back, no service restarted), and a lossy link
(nftables drops 5 % of B's packets both ways: the robot walks on). Figures in
docs/reliability.md."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from netns import can_make_namespaces, make_hosts, robot_across

pytestmark = pytest.mark.skipif(
    can_make_namespaces() is not None, reason=can_make_namespaces() or ""
)

PARTITION_S = 2.0
WALK_BEFORE_S = 3.0  # walking on both sides of the partition
WALK_AFTER_S = 8.0
MOVED_M = 0.02  # walking again: this far beyond the pose at the link's return

# On host A: drive at 0.1 m/s, print "walking" once poses arrive, then every pose as
# (monotonic time, x, watchdog seen since the last pose) when done.
PROBE = r"""
import json, sys, time
from ragno.runtime import codec
from ragno.msgs import VelocityCommand, keys
from ragno.runtime.options import NodeOptions, open_session
robot, endpoint, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
s = open_session(NodeOptions(robot=robot, mode="client", connect=[endpoint]))
poses, trips = [], []
s.declare_subscriber(keys.TRUTH_POSE.expr(robot), lambda m: poses.append(
    (time.monotonic(), codec.decode(keys.TRUTH_POSE, m.payload.to_bytes()).x)))
s.declare_subscriber(keys.STATE_JOINTS.expr(robot), lambda m: trips.append(time.monotonic())
    if codec.decode(keys.STATE_JOINTS, m.payload.to_bytes()).watchdog_tripped else None)
health = {}  # service -> (monotonic time, state name, detail, stats) of its last report
def on_health(m):
    h = codec.decode(keys.HEALTH, m.payload.to_bytes())
    health[str(m.key_expr).rsplit("/", 1)[-1]] = (
        time.monotonic(), h.State.Name(h.state), h.detail, dict(h.stats))
s.declare_subscriber(keys.HEALTH.wildcard(robot), on_health)
pub = s.declare_publisher(keys.CMD_VELOCITY.expr(robot))
cmd = VelocityCommand(vx=0.1)
t_end = time.monotonic() + 90
while not poses and time.monotonic() < t_end:
    cmd.header.seq += 1; pub.put(codec.encode(cmd)); time.sleep(0.1)
print("walking", flush=True)
t_end = time.monotonic() + seconds
while time.monotonic() < t_end:
    cmd.header.seq += 1; pub.put(codec.encode(cmd)); time.sleep(0.1)
print(json.dumps({"poses": poses, "trips": trips, "health": health}), flush=True)
s.close()
"""


@pytest.fixture
def hosts():
    h = make_hosts()
    yield h
    h.delete()


def _two_hosts(hosts, service_env, tmp_path, robot_name, seconds: float, gait_via=None):
    """Router and sim on A, gait on B (through `gait_via`, an endpoint on B, when given),
    and the probe on A driving for `seconds`."""
    endpoint, env, procs = robot_across(hosts, service_env, tmp_path, gait_via)
    probe = subprocess.Popen(
        hosts.cmd(hosts.a, [sys.executable, "-c", PROBE, robot_name, endpoint, str(seconds)]),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return procs, probe


@pytest.mark.slow
def test_a_2s_partition_holds_then_resumes(hosts, service_env, tmp_path, robot_name):
    veth_b = "rvb" + hosts.b.rsplit("-", 1)[1]
    seconds = WALK_BEFORE_S + PARTITION_S + WALK_AFTER_S
    procs, probe = _two_hosts(hosts, service_env, tmp_path, robot_name, seconds)
    try:
        assert probe.stdout.readline().strip() == "walking", probe.stderr.read()
        time.sleep(WALK_BEFORE_S)
        link = ["ip", "-n", hosts.b, "link", "set", veth_b]
        subprocess.run([*link, "down"], check=True, timeout=10)
        t_down = time.monotonic()
        time.sleep(PARTITION_S)
        subprocess.run([*link, "up"], check=True, timeout=10)
        t_up = time.monotonic()
        out, err = probe.communicate(timeout=60)
        data = json.loads(out.strip().splitlines()[-1])
        poses, trips = data["poses"], data["trips"]
        x_down = [x for t, x in poses if t <= t_down][-1]
        x_up = [x for t, x in poses if t <= t_up][-1]
        held = [x for t, x in poses if t_down + 0.5 < t <= t_up]
        again = [t for t, x in poses if t > t_up and x - x_up > MOVED_M]
        hold_t = min((t for t in trips if t > t_down), default=float("nan")) - t_down
        resume = again[0] - t_up if again else float("nan")
        print(
            f"\npartition {PARTITION_S:g} s: watchdog tripped {hold_t:.2f} s after the link "
            f"went down; moved {abs(x_up - x_down) * 1000:.0f} mm while down; walking again "
            f"({MOVED_M * 100:.0f} cm) {resume:.2f} s after it came back; "
            f"walked {poses[-1][1] - x_up:.3f} m after"
        )
        assert held and max(held) - min(held) < 0.02  # holding, not walking on
        assert again, "the walk did not resume"
        assert all(p.proc.poll() is None for p in procs)  # nothing restarted or died
    finally:
        if probe.poll() is None:
            probe.kill()
        for p in reversed(procs):
            p.stop()


LOSS_PERCENT = 5
DELAY_MS = 50
LOSSLESS_S, LOSSY_S = 5.0, 10.0
RELAY_PORT = 7448  # on B's loopback: the gait's way to the router, 50 ms later each way


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("nft") is None, reason="nftables is not installed (make test)")
def test_a_slow_lossy_link_still_walks(hosts, service_env, tmp_path, robot_name):
    """The control host's link 50 ms slower each way (a relay on B: this kernel has no
    sch_netem) and, mid-walk, 5 % of its packets dropped both ways by the kernel
    (nftables): the robot walks on, at what speed, with what servo-watchdog trips."""
    relay = subprocess.Popen(
        hosts.cmd(
            hosts.b,
            [sys.executable, str(Path(__file__).with_name("delay_relay.py")), str(RELAY_PORT),
             f"{hosts.addr_a}:7447", str(DELAY_MS)],
        ),
        stdout=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    assert relay.stdout.readline().strip() == "ready"
    procs, probe = _two_hosts(
        hosts,
        service_env,
        tmp_path,
        robot_name,
        LOSSLESS_S + LOSSY_S,
        gait_via=f"tcp/127.0.0.1:{RELAY_PORT}",
    )
    nft = ["ip", "netns", "exec", hosts.b, "nft"]
    try:
        assert probe.stdout.readline().strip() == "walking", probe.stderr.read()
        time.sleep(LOSSLESS_S)
        subprocess.run([*nft, "add", "table", "inet", "loss"], check=True, timeout=10)
        veth_b = "rvb" + hosts.b.rsplit("-", 1)[1]
        for hook, dev in (("input", "iifname"), ("output", "oifname")):
            subprocess.run(
                [*nft, "add", "chain", "inet", "loss", hook,
                 f"{{ type filter hook {hook} priority 0; }}"],
                check=True, timeout=10,
            )  # fmt: skip
            subprocess.run(
                [*nft, "add", "rule", "inet", "loss", hook, dev, veth_b, "numgen", "random",
                 "mod", "100", "<", str(LOSS_PERCENT), "counter", "drop"],
                check=True, timeout=10,
            )  # fmt: skip
        t_lossy = time.monotonic()
        out, err = probe.communicate(timeout=60)
        counters = subprocess.run(
            [*nft, "list", "table", "inet", "loss"], capture_output=True, text=True, timeout=10
        ).stdout
        dropped = sum(int(n) for n in re.findall(r"counter packets (\d+)", counters))
        data = json.loads(out.strip().splitlines()[-1])
        poses, trips = data["poses"], data["trips"]
        clean = [(t, x) for t, x in poses if t_lossy - LOSSLESS_S + 1.0 < t <= t_lossy]
        lossy = [(t, x) for t, x in poses if t > t_lossy + 1.0]
        speed = lambda ps: (ps[-1][1] - ps[0][1]) / (ps[-1][0] - ps[0][0])  # noqa: E731
        v_clean, v_lossy = speed(clean), speed(lossy)
        lossy_trips = [t for t in trips if t > t_lossy]
        health = {k: v for k, v in data["health"].items() if v[0] > t_lossy}
        gait = health["gait"][3]
        print(
            "\nhealth at the end of the lossy walk: "
            + "; ".join(f"{k} {v[1]} {v[2]!r}".rstrip(" '") for k, v in sorted(health.items()))
            + f"; gait stale_state {gait.get('stale_state')}, state_lag_ms "
            f"{gait.get('state_lag_ms', 0):.0f}, ticks {gait.get('ticks')}"
        )
        print(
            f"\n{DELAY_MS} ms each way: {v_clean:.3f} m/s; and {LOSS_PERCENT} % loss "
            f"({dropped} packets dropped): {v_lossy:.3f} m/s, {len(lossy_trips)} "
            f"watchdog-tripped states of {len(lossy)} poses"
        )
        assert dropped > 0  # the link was lossy
        assert v_lossy > 0.5 * v_clean > 0  # it still walks
        assert all(p.proc.poll() is None for p in procs)
    finally:
        if probe.poll() is None:
            probe.kill()
        for p in reversed(procs):
            p.stop()
        relay.kill()
