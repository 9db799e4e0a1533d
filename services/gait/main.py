"""The gait service: velocity and gait commands in, joint commands and leg phases out, real time or lockstep.

Inputs: cmd/velocity, cmd/gait, state/joints, state/contacts, state/imu, sim/clock,
reflex/events (early and missed contacts change the gait strategy: ragno.gait.strategy).
Outputs, every control tick: cmd/joints (18 references, LegMode SWING for swing legs so
the foot-switch reflex blocks them on contact, RELEASE for a blocked leg back in stance),
gait/phase (per leg swing/stance, phase, time to touchdown or liftoff; support margin;
transitioning; clamp_reason) and state/odometry.

Time: in real time the loop runs on `node.ticks(rate_hz)` and commands carry tick 0.
In lockstep (`--lockstep`, or as soon as a Clock with lockstep=true arrives) it computes
and publishes exactly one JointCommand per sim/clock message, with that clock's tick,
on the clock's sim_time (`node.set_clock`): never the wall clock, so a run repeats.
The engine (`ragno.gait.GaitEngine`) is only touched from the loop thread; callbacks
queue their messages.
"""

from __future__ import annotations

import heapq
import logging
import math
import queue
import threading
import time

import numpy as np

from ragno.config import ConfigError
from ragno.gait import GaitEngine, GaitSettings, Odometry, Sensors, Tick, pattern
from ragno.gait.settings import changes_from_gait_params
from ragno.gait.strategy import EARLY, MISSED
from ragno.msgs import (
    BodyPose,
    GaitCommand,
    GaitPhase,
    GaitType,
    JointCommand,
    LegPhase,
    ReflexEvent,
    keys,
)
from ragno.msgs.stamps import stamp_s
from ragno.robot import kinematics
from ragno.runtime.node import Node, NodeOptions
from ragno.runtime.service import entry

log = logging.getLogger("ragno.gait")
ACTION_NAMES = {
    GaitCommand.ACTION_WALK: "walk",
    GaitCommand.ACTION_STAND: "stand",
    GaitCommand.ACTION_SIT: "sit",
    GaitCommand.ACTION_STOP: "stop",
}
CLAMP_LOG_PERIOD = 5.0  # s: a persisting clamp is logged again this often
# Real time: velocity commands are taken on this grid (vx, vy m/s; wz rad/s). The stride
# limiter evaluates a cycle per new command (~2 ms, ~5 ms clamped; it was 20-40 ms, more
# than a control period on a loaded 2-core host); a planner's continuously varying
# commands made nearly every one new, so ticks ran late and the robot got no fresh
# command for a quarter of its ticks.
# On the grid, nearby commands share the limiter's cached answer. Lockstep takes
# commands as they are (the tick waits for the gait anyway).
VELOCITY_GRID = (0.005, 0.005, 0.02)
REFLEX_KINDS = {ReflexEvent.KIND_EARLY_CONTACT: EARLY, ReflexEvent.KIND_MISSED_CONTACT: MISSED}


class GaitService:
    """The engine on the network. `run()` is the loop; everything else feeds it."""

    def __init__(self, node: Node, cfg: GaitSettings):
        self.node, self.cfg = node, cfg
        self.engine = GaitEngine(cfg)
        self.odom = Odometry()
        self.inbox: queue.Queue = queue.Queue()
        self.clocks: queue.Queue = queue.Queue()
        self.lockstep = cfg.lockstep
        self.pub_joints = node.publisher(keys.CMD_JOINTS)
        # gait/phase is queued and the express state/odometry right after it flushes
        # both in one Zenoh batch (the registry's `batched` profile).
        self.pub_phase = node.publisher(keys.GAIT_PHASE)
        self.pub_odom = node.publisher(keys.STATE_ODOM)
        self._lock = threading.Lock()
        self._new_state = threading.Event()  # a state message arrived (real time)
        self._joints = None  # (msg, arrival monotonic)
        self._contacts = None
        self._imu = None
        self._sim_clock: tuple[float, float] | None = None  # real-time sim: (sim_time, mono)
        self.ticks = 0
        self.rejected_commands = 0
        self.tick_ms = 0.0
        self._clamp_logged = ("", -math.inf)
        self._last_mode = ""
        self._t_odom: float | None = None
        self._held: list = []  # lockstep: commands stamped for a later tick
        self._last_tick = -1
        self.stale_state = 0
        self._last_cmd: JointCommand | None = None
        self._held_seq = 0
        self._t = 0.0  # the present tick's time
        self.reflex_events = 0
        # The plan a switch reading belongs to: JointState.command_seq names the command
        # the robot was executing at that stamp; its stamp is the plan's time.
        self._cmd_t: dict[int, float] = {}  # cmd/joints seq -> its stamp
        self._applied: dict[float, int] = {}  # state stamp -> command_seq
        self.lag_ms = 0.0  # state stamp - its command's stamp
        node.subscribe(keys.STATE_JOINTS, self._on_joints)
        node.subscribe(keys.STATE_CONTACTS, lambda m: self._latest("_contacts", m))
        node.subscribe(keys.STATE_IMU, lambda m: self._latest("_imu", m))
        node.subscribe(keys.CMD_VELOCITY, lambda m: self.inbox.put(("velocity", m)))
        node.subscribe(keys.CMD_GAIT, lambda m: self.inbox.put(("gait", m)))
        node.subscribe(keys.SIM_CLOCK, self._on_clock)
        node.subscribe(keys.REFLEX_EVENTS, self._on_reflex)
        node.on_params(self._on_params)
        for name, fn in (
            ("ticks", lambda: self.ticks),
            ("tick_ms", lambda: self.tick_ms),
            ("lockstep", lambda: float(self.lockstep)),
            ("gait_switches", lambda: self.engine.switches),
            ("commands_rejected", lambda: self.rejected_commands),
            ("stale_state", lambda: self.stale_state),
            ("state_lag_ms", lambda: self.lag_ms),
            ("reflex_events", lambda: self.reflex_events),
            ("strategy_level", lambda: self.engine.policy.level),
            ("strategy_changes", lambda: self.engine.policy.changes),
        ):
            node.add_stat(name, fn)

    # ------------------------------------------------------------------ callbacks
    def _latest(self, slot: str, msg) -> None:
        with self._lock:
            setattr(self, slot, (msg, time.monotonic()))
        self._new_state.set()

    def _on_joints(self, msg) -> None:
        with self._lock:
            self._joints = (msg, time.monotonic())
            if msg.command_seq:
                self._applied[stamp_s(msg)] = msg.command_seq
                if len(self._applied) > 200:
                    for k in list(self._applied)[:100]:
                        del self._applied[k]
        self._new_state.set()

    def _plan_time(self, contacts_msg) -> float | None:
        """Stamp of the command in effect when these switches were read (the joint state
        of the same stamp names it; else the latest joint state's), None if unknown."""
        ts = stamp_s(contacts_msg)
        with self._lock:
            seq = self._applied.get(ts)
            if seq is None and self._joints is not None:
                seq = self._joints[0].command_seq
        t_cmd = self._cmd_t.get(seq) if seq else None
        if t_cmd is not None:
            self.lag_ms = 1000 * (ts - t_cmd)
        return t_cmd

    def _sent(self, t: float) -> None:
        self._cmd_t[self.pub_joints.seq] = t
        if len(self._cmd_t) > 400:
            for k in list(self._cmd_t)[:200]:
                del self._cmd_t[k]

    def _on_clock(self, msg) -> None:
        if msg.lockstep:
            if not self.lockstep:
                log.info("lockstep clock seen: answering sim/clock ticks from now on")
            self.lockstep = True
            self.clocks.put(msg)
        else:
            self._sim_clock = (msg.sim_time, time.monotonic())

    def _on_reflex(self, msg) -> None:
        if msg.kind in REFLEX_KINDS:
            self.inbox.put(("reflex", msg))

    def _on_params(self, new: GaitSettings) -> None:
        self.engine.check(new)  # ConfigError: the query is answered with it
        self.inbox.put(("settings", new))

    # ------------------------------------------------------------------ the loop
    def _drain(self, t: float) -> None:
        while True:
            try:
                kind, msg = self.inbox.get_nowait()
            except queue.Empty:
                break
            if self.lockstep and kind not in ("settings", "reflex") and stamp_s(msg) > t + 1e-9:
                # Stamped ahead on sim time: held for its tick, so a scripted timeline
                # acts at the same tick however fast this machine is.
                heapq.heappush(self._held, (stamp_s(msg), self._held_seq, kind, msg))
                self._held_seq += 1
                continue
            self._handle(kind, msg)
        while self._held and self._held[0][0] <= t + 1e-9:
            _, _, kind, msg = heapq.heappop(self._held)
            self._handle(kind, msg)

    def _handle(self, kind: str, msg) -> None:
        try:
            if kind == "velocity":
                v = (msg.vx, msg.vy, msg.wz)
                if not self.lockstep:
                    v = tuple(round(x / g) * g for x, g in zip(v, VELOCITY_GRID, strict=True))
                self.engine.set_velocity(*v)
            elif kind == "gait":
                self._gait_command(msg)
            elif kind == "reflex":
                # counted at the tick it arrives on (the reflex service may stamp on
                # another clock); the engine's own foot-switch events are exact
                self.reflex_events += 1
                if self.engine.observe_reflex(self._t, int(msg.leg), REFLEX_KINDS[msg.kind]):
                    log.info(
                        "t=%.2f: reflex: leg %d %s (%s)",
                        self._t,
                        msg.leg,
                        REFLEX_KINDS[msg.kind],
                        msg.detail,
                    )
            elif kind == "settings":
                self.engine.update(
                    {
                        k: v
                        for k, v in msg.to_dict().items()
                        if getattr(self.engine.pending_settings, k) != v
                    }
                )
        except (ConfigError, ValueError) as exc:
            self.rejected_commands += 1
            log.warning("rejected a %s command: %s", kind, exc)
        # the params queryable shows what the engine runs (gait commands change it too)
        self.node.params = self.engine.pending_settings

    def _gait_command(self, msg: GaitCommand) -> None:
        gait = None if msg.gait == GaitType.GAIT_UNSPECIFIED else pattern(msg.gait).name
        changes = {}
        if msg.HasField("params"):
            changes = changes_from_gait_params(msg.params, gait or self.engine.s.gait)
        action = ACTION_NAMES.get(msg.action)
        self.engine.command(action, gait, changes)
        log.info(
            "gait command: %s%s%s",
            action or "-",
            f", gait {gait}" if gait else "",
            f", {changes}" if changes else "",
        )

    def _sensors(self, t: float) -> Sensors:
        with self._lock:
            joints, contacts, imu = self._joints, self._contacts, self._imu
        s = Sensors()
        timeout = self.engine.s.state_timeout
        if joints is not None:
            msg, arrived = joints
            age = (t - stamp_s(msg)) if self.lockstep else (time.monotonic() - arrived)
            s.state_ok = age <= timeout
            s.joints = np.asarray(msg.position, dtype=float)
            if len(msg.blocked) == 6:
                s.blocked = np.asarray(msg.blocked, dtype=bool)
        else:
            s.state_ok = False
        if contacts is not None:
            s.contacts = np.asarray(contacts[0].contact, dtype=bool)
            s.plan_t = self._plan_time(contacts[0])
        if imu is not None and (self.lockstep or time.monotonic() - imu[1] <= timeout):
            s.tilt = (imu[0].roll, imu[0].pitch)
            s.gyro_z = imu[0].gyro_z
        return s

    def step(self, t: float, tick: int) -> Tick:
        t0 = time.perf_counter()
        self._t = t
        self._drain(t)
        sn = self._sensors(t)
        out = self.engine.step(t, sn)
        self._publish(out, t, tick, sn)
        self.ticks += 1
        self.tick_ms = 1000 * (time.perf_counter() - t0)
        self._report(out, t)
        return out

    def _publish(self, out: Tick, t: float, tick: int, sn: Sensors) -> None:
        if out.q is None:
            cmd = JointCommand(hold=True, tick=tick)
        else:
            cmd = JointCommand(position=out.q.tolist(), mode=out.modes, tick=tick)
        self.pub_joints.put(cmd, stamp=t)
        self._sent(t)
        self._last_cmd = cmd
        ph = GaitPhase(
            gait=out.gait.gait_type,
            transitioning=out.transitioning,
            clamp_reason=out.clamp_reason,
            stability_margin=max(-1.0, out.margin),
        )
        for i in range(6):
            ph.legs.append(
                LegPhase(
                    swing=bool(out.swing[i]),
                    phase=float(out.phase[i]),
                    touchdown_in=float(out.event_in[i]),
                )
            )
        dt = 1.0 / self.engine.s.rate_hz if self._t_odom is None else t - self._t_odom
        self._t_odom = t
        feet = kinematics.feet_body(sn.joints) if sn.joints is not None else None
        stance = out.stance if sn.contacts is None else out.stance & sn.contacts
        self.odom.update(
            max(dt, 0.0),
            feet,
            stance,
            out.twist,
            self.engine.heading.yaw if self.engine.heading.have_gyro else None,
        )
        o = self.odom
        odom = BodyPose(
            x=o.x,
            y=o.y,
            z=self.engine.height.h,
            yaw=o.yaw,
            roll=self.engine.level.tilt[0],
            pitch=self.engine.level.tilt[1],
            vx=o.vx,
            vy=o.vy,
            wz=o.wz,
            source="odometry",
        )
        self.pub_phase.put(ph, stamp=t)  # queued, then flushed with the odometry
        self.pub_odom.put(odom, stamp=t)

    def _report(self, out: Tick, t: float) -> None:
        for e in out.events:
            log.info("t=%.2f: %s", t, e)
        if out.mode != self._last_mode:
            log.info("t=%.2f: %s (%s)", t, out.mode, out.gait.name)
            self._last_mode = out.mode
        reason, when = self._clamp_logged
        if out.clamp_reason and (out.clamp_reason != reason or t - when > CLAMP_LOG_PERIOD):
            lim = self.engine.limit
            log.warning(
                "command clamped to %s: %s",
                np.round(lim.twist, 3).tolist() if lim else "-",
                out.clamp_reason,
            )
            self._clamp_logged = (out.clamp_reason, t)
        elif not out.clamp_reason and reason:
            self._clamp_logged = ("", -math.inf)

    def run(self) -> None:
        node = self.node
        while not node.stopping:
            if self.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()

    def _run_realtime(self) -> None:
        """A tick per robot tick: the loop steps as soon as a new joint state (and the
        switches and IMU of the same stamp) has arrived, so every control period of the
        robot gets a fresh command computed from its own state — on a free-running
        50 Hz timer beating against the robot's, a quarter of the robot's ticks got no
        new command and one in ten lost one, and the jerky feet shook the inclinometer
        (5x the noise of lockstep) into tilting the body. At most `rate_hz`; without
        state for 1.5 periods it ticks on the wall clock (the engine then holds a
        stable stance). The time base is the robot's own clock: the latest joint
        state's stamp (sim time from a sim, wall time from the bridge), extrapolated
        since its arrival, never going back. Nothing is stepped before the first joint
        state, so a gait started before the robot never sees its time jump backwards."""
        node = self.node
        node.ready()
        period = 1.0 / self.engine.s.rate_hz
        last = -math.inf
        stepped = None  # stamp of the joint state last stepped on
        last_step = -math.inf
        gap = 1.5  # periods without state before a wall-clock tick
        while not node.stopping:
            if self.lockstep:
                return
            wait = last_step + gap * period - time.monotonic()
            self._new_state.wait(max(0.0, min(wait, 0.1)))
            self._new_state.clear()
            with self._lock:
                joints = self._joints
            if joints is None:
                continue
            now = time.monotonic()
            fresh = stamp_s(joints[0]) != stepped
            if (fresh and now - last_step < 0.8 * period) or (
                not fresh and now - last_step < gap * period - 1e-4
            ):
                continue
            gap = 1.5 if fresh else 1.0  # no state: on the wall clock at rate_hz
            if fresh:
                self._wait_tick(stamp_s(joints[0]), now + 0.004)
            with self._lock:
                joints = self._joints
            msg, arrived = joints
            now = time.monotonic()
            t = max(last, stamp_s(msg) + now - arrived)
            last, stepped, last_step = t, stamp_s(msg), now
            node.set_clock(lambda t=t: t)
            self.step(t, 0)

    def _wait_tick(self, stamp: float, until: float) -> None:
        """Real time: the switches and IMU of a joint state's tick follow it by a few
        hundred microseconds; wait for them (until `until`, monotonic)."""
        while time.monotonic() < until:
            with self._lock:
                rest = (self._contacts, self._imu)
            if all(r is None or stamp_s(r[0]) >= stamp - 1e-9 for r in rest):
                return
            self._new_state.wait(0.0005)
            self._new_state.clear()

    def _run_lockstep(self) -> None:
        node = self.node
        node.ready()
        while not node.stopping:
            try:
                clk = self.clocks.get(timeout=0.1)
            except queue.Empty:
                continue
            t = clk.sim_time
            if clk.tick == self._last_tick and self._last_cmd is not None:
                # the sim asks again for a tick we answered (it resends its first tick
                # until an answer arrives): the same answer, the engine does not step
                self.pub_joints.put(self._last_cmd, stamp=t)
                self._sent(t)
                continue
            node.set_clock(lambda t=t: t)
            self._wait_state(t)
            self.step(t, clk.tick)
            self._last_tick = clk.tick

    def _wait_state(self, t: float, timeout: float = 0.5) -> None:
        """The sim publishes a tick's state before its clock; if the clock overtook some
        of it on the way (a loaded machine), wait for it: answering on stale state would
        make the run depend on the machine. After `timeout` go on, and say so."""
        end = time.monotonic() + timeout
        while True:
            with self._lock:
                slots = (self._joints, self._contacts, self._imu)
            # Joint state is required (a first clock can overtake the first state);
            # contacts and IMU only when they exist at all.
            if slots[0] is not None and all(s is None or stamp_s(s[0]) >= t - 1e-6 for s in slots):
                return
            if time.monotonic() >= end:
                self.stale_state += 1
                log.warning(
                    "lockstep: the state for t=%.3f did not arrive within %.1f s; "
                    "answering on older state (%d times)",
                    t,
                    timeout,
                    self.stale_state,
                )
                return
            time.sleep(0.0002)


def main(cfg: GaitSettings, opts: NodeOptions) -> int:
    with Node("gait", opts, params=cfg) as node:
        svc = GaitService(node, cfg)
        log.info(
            "gait: %s, %s",
            cfg.gait,
            "lockstep"
            if cfg.lockstep
            else f"real time {cfg.rate_hz:g} Hz (lockstep when the sim's clock says so)",
        )
        svc.run()
        log.info("gait: stopped after %d ticks (%d gait switches)", svc.ticks, svc.engine.switches)
    return 0


register, run = entry("gait", GaitSettings, main, check=GaitEngine)
