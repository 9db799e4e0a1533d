"""The planner's loops: real time on the wall clock, lockstep on the poses' sim time."""

from __future__ import annotations

import math
import time

from ragno.msgs import LockstepAck, keys
from ragno.msgs.stamps import stamp_s

MAX_AGE_S = 1.0  # real time: an older pose is unused (then nothing is sent: the gait holds)
MAP_EVERY_S = 0.5  # planner/map this often (robot time in lockstep, wall in real time)
# Lockstep: a tick at sim time t puts on the map the frames stamped up to t - LAG_S and
# stamps its command t + LAG_S. Two control ticks: by then the frame's obstacles, and the
# command, have had a full sim-gait round trip to arrive, whatever the machine's load.
LAG_S = 0.04
EPS = 1e-6
POSE_WAIT_S = 0.2
FUSED_WAIT_S = 5.0  # lockstep: the longest wait for vision's pose of a frame
FUSED_POLL_S = 0.002


def _step(node, pilot, pubs, pose, cutoff: float, stamp: float) -> None:
    """One tick: the command (and the route when it changed) while following a path."""
    if not pilot.active:
        return
    cmd = pilot.tick(pose, cutoff, node.params.avoid)
    pubs[0].put(cmd, stamp=stamp)
    route = pilot.report()
    if route is not None:
        pubs[1].put(route)


class GaitReady:
    """Real time: whether the gait walks a command now. While it stands up (its gait/phase
    says so, or none has come within MAX_AGE_S) a path is not followed yet: commands sent
    then would be clamped by a posture that cannot walk, and each new one costs the gait's
    stride limiter an evaluation while the robot rises."""

    def __init__(self, node, log):
        self.phase, self.log = node.latest(keys.GAIT_PHASE), log
        self.waits = 0  # ticks a path waited for the gait
        self._waiting = False

    def __call__(self) -> bool:
        ph = self.phase.get(max_age=MAX_AGE_S)
        ready = ph is not None and not ph.standing_up
        if ready == self._waiting:
            self._waiting = not ready
            self.log.info(
                "the gait is ready: following the path"
                if ready
                else "waiting for the gait to stand up before following the path"
            )
        self.waits += not ready
        return ready


def realtime(node, cfg, pilot, pubs, map_pub, pose_key) -> None:
    """Ticks on the wall clock with the latest pose; frames go on the map as they come.
    Velocity commands carry the pose's stamp (sim time in the sim), so a lockstep gait
    applies them at once. A path waits for the gait to stand up (`GaitReady`)."""
    pose = node.latest(pose_key)
    node.subscribe(pose_key, pilot.on_pose)
    ready = GaitReady(node, pilot.log)
    node.add_stat("gait_waits", lambda: float(ready.waits))
    next_map = 0.0
    for _ in node.ticks(cfg.rate_hz):
        p = pose.get(max_age=MAX_AGE_S)
        if p is None:
            continue
        if not pilot.active or ready():
            _step(node, pilot, pubs, p, math.inf, stamp_s(p))
        if time.monotonic() >= next_map:
            next_map = time.monotonic() + MAP_EVERY_S
            _put_map(pilot, map_pub, stamp_s(p))


def lockstep(node, cfg, pilot, pubs, map_pub, poses) -> None:
    """Ticks on the poses' sim time (every 1/rate_hz), each acknowledged on sim/ack with
    the next tick's time: the sim does not pass that time before the next acknowledgement."""
    ack_pub = node.publisher(keys.LOCKSTEP_ACK)
    period = 1.0 / cfg.rate_hz
    next_t, next_map = None, 0.0
    while not node.stopping:
        p = poses.get(POSE_WAIT_S)
        if p is None:
            continue
        pilot.on_pose(p)
        t = stamp_s(p)
        if next_t is not None and next_t - 2 * period < t < next_t - EPS:
            continue  # between ticks (a time far back: the sim restarted, tick now)
        _wait_fused(node, pilot, t - LAG_S)
        _step(node, pilot, pubs, p, t - LAG_S, t + LAG_S)
        if t >= next_map - EPS or t < next_map - 2 * MAP_EVERY_S:
            next_map = t + MAP_EVERY_S
            _put_map(pilot, map_pub, t)
        next_t = (math.floor(t / period + EPS) + 1) * period
        # sent: its velocities so far, each put before this (the gait waits for them)
        ack = LockstepAck(party="planner", until=next_t, sent=pubs[0].seq)
        ack.header.stamp.CopyFrom(p.header.stamp)
        ack_pub.put(ack)


def _wait_fused(node, pilot, cutoff: float) -> None:
    """Lockstep, fused pose: until vision's pose of the last frame up to the cutoff is in
    (it may come after the frame's acknowledgement), at most FUSED_WAIT_S (then counted)."""
    deadline = time.monotonic() + FUSED_WAIT_S
    while not pilot.fused_ready(cutoff) and not node.stopping:
        if time.monotonic() >= deadline:
            pilot.fused_timeouts += 1
            return
        time.sleep(FUSED_POLL_S)


def _put_map(pilot, map_pub, t: float) -> None:
    msg = pilot.map_msg()
    if msg is not None:
        map_pub.put(msg, stamp=t)
