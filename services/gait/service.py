"""The gait engine on the network: state and commands in, each tick stepped and sent out."""

from __future__ import annotations

import gc
import logging
import time

from ragno.services.gait.clock import ClockPolicy
from ragno.services.gait.commands import Commands
from ragno.services.gait.outputs import Outputs, TickLog
from ragno.services.gait.state import RobotState, StateRings

from ragno.gait import GaitEngine, GaitSettings, Tick
from ragno.msgs import keys
from ragno.robot import kernels
from ragno.runtime.node import Node

log = logging.getLogger("ragno.gait")
# The compiled kernels are loaded before the service announces itself and ticks, waited
# for this long (a cached load takes ~0.5-1 s of CPU; the first after a checkout compiles,
# and goes on on its thread past this, the ticks taking the numpy paths until it is in)
KERNELS_WAIT = 10.0  # s


class GaitService:
    """The engine on the network. `run()` is the loop; everything else feeds it."""

    def __init__(self, node: Node, cfg: GaitSettings):
        self.engine = engine = GaitEngine(cfg)
        self.robot = RobotState()
        self.out = Outputs(node, engine, on_sent=self.robot.sent)
        self.commands = Commands(node, engine)
        self.rings = self._state_intake(node, cfg.lockstep)
        self.clock = ClockPolicy(
            node,
            cfg.lockstep,
            self.robot,
            on_restart=self.new_time_base,
            arrived=self.commands.arrived,
            take_state=self.rings.take if self.rings else None,
            inline=cfg.lockstep,
        )
        self.tick_log = TickLog(engine)
        self.ticks, self.tick_ms = 0, 0.0
        # lockstep: the clock's callback on Zenoh's receiving thread, which steps a tick
        # whose inputs are all in (ClockPolicy's inline ticks) and queues the others for
        # the loop: no other thread is woken on the tick's path
        node.subscribe(keys.SIM_CLOCK, self.clock.on_clock, direct=cfg.lockstep)
        node.subscribe(keys.REFLEX_EVENTS, self.commands.on_reflex)
        node.on_params(self.commands.on_params)
        stats = {
            "ticks": lambda: self.ticks,
            "tick_ms": lambda: self.tick_ms,
            "lockstep": lambda: float(self.clock.lockstep),
            "gait_switches": lambda: self.engine.switches,
            "commands_received": lambda: self.commands.received,
            "commands_coalesced": lambda: self.commands.coalesced,
            "commands_repeated": lambda: self.commands.repeated,
            "commands_rejected": lambda: self.commands.rejected,
            "command_rings_full": lambda: sum(r.full for _, r in self.commands.rings),
            "state_rings_full": lambda: self.rings.full if self.rings else 0,
            "stale_state": lambda: self.clock.stale_state,
            "inline_ticks": lambda: self.clock.inline_ticks,
            "inputs_missing": lambda: self.clock.inputs_missing,
            "robot_ticks_skipped": lambda: self.clock.robot_ticks_skipped,
            "state_lag_ms": lambda: self.robot.lag_ms,
            "reflex_events": lambda: self.commands.reflex_events,
            "strategy_level": lambda: self.engine.policy.level,
            "strategy_changes": lambda: self.engine.policy.changes,
            "time_base_restarts": lambda: self.clock.timebase.restarts,
        }
        for name, fn in stats.items():
            node.add_stat(name, fn)
        self._kernels = kernels.ENABLED

    def _state_intake(self, node: Node, lockstep: bool) -> StateRings | None:
        """The state's subscriptions: in lockstep Zenoh's rings, which the loop takes
        when a clock has come (StateRings); in real time callbacks, each arrival
        noticed at once (a tick follows each joint state)."""
        if lockstep:
            return StateRings(node, self.robot)
        node.subscribe(keys.STATE_JOINTS, self.robot.on_joints)
        node.subscribe(keys.STATE_CONTACTS, self.robot.on_contacts)
        node.subscribe(keys.STATE_IMU, self.robot.on_imu)
        return None

    def new_time_base(self, old: float, t: float) -> None:
        """The robot's clock restarted: a fresh engine (it starts from the measured joints
        on the new clock), keeping the settings, the commanded velocity and action."""
        old_engine = self.engine
        self.engine = engine = GaitEngine(old_engine.pending_settings)
        engine.v_cmd, engine.action = old_engine.v_cmd.copy(), old_engine.action
        self.out.engine = self.tick_log.engine = engine
        self.commands.new_engine(engine)

    def step(self, t: float, tick: int) -> Tick:
        """One tick at time t: due commands in, the engine stepped on the latest state, out."""
        t0 = time.perf_counter()
        lockstep = self.clock.lockstep
        self.commands.apply_due(t, lockstep)
        sn = self.robot.sensors(t, lockstep, self.engine.s.state_timeout)
        out = self.engine.step(t, sn)
        self.out.publish(out, t, tick, sn)
        self.ticks += 1
        self.tick_ms = 1000 * (time.perf_counter() - t0)
        self.tick_log.tick(out, t)
        return out

    def run(self) -> None:
        if self._kernels:
            # The compiled kernels (the same bits as the numpy paths) load before the
            # service is announced (its liveliness token, `clock.run`) and ticks, in both
            # time modes: loading them (~0.5-1 s of CPU, holding the GIL) beside the ticks
            # would cost the gait its ticks, and the stride limiter without them costs a
            # new command more than a tick's budget. A lockstep run starts its sim once
            # the gait is announced (ragno/experiment/runner.py), so the loading falls
            # before its first clock, not inside its measured time.
            th = kernels.warm_up(self._kernels_ready)
            if th is not None:
                th.join(KERNELS_WAIT)
        _freeze()
        self.clock.run(self.step, self.out.resend, self.engine.s.rate_hz)

    def _kernels_ready(self, took: dict) -> None:
        log.info("compiled kernels ready (s): %s", took)
        _freeze()  # what loading them left alive (numba's objects) too


def _freeze() -> None:
    """What is alive now (the imports: numba, zenoh, protobuf, ~10^5 objects) lives as long
    as the process: out of the collector's sight, a full collection no longer walks it
    (0.1-0.3 s on this host, 5-15 ticks without a command in real time)."""
    gc.collect()
    gc.freeze()
