"""When the gait ticks, and on which time: once per robot state in real time, once per sim/clock.

Real time: a tick as soon as a new joint state (and the switches and IMU of its stamp)
has arrived, at most at `rate_hz`, so every control period of the robot gets a command
computed from its own state; a free-running timer beating against the robot's would
leave some of its ticks without a new command and jerk the feet. Without state for
STATE_GAP periods it ticks on the wall clock at `rate_hz` (the engine then holds a stable
stance). The time is the robot's own clock: the latest joint state's stamp (sim time from
a sim, wall time from the bridge), extrapolated since its arrival, never going back.
Nothing is stepped before the first joint state, so a gait started before the robot
never sees its time jump backwards. A robot time base that restarts (a stamp well behind
the latest: the sim restarted, another robot source) is followed: the tick memory is
dropped and `on_restart` builds a fresh engine on the new clock, which would otherwise
stay frozen at the old clock until the new one passed it.

Lockstep (`--lockstep`, or from the first Clock with lockstep=true on): exactly one tick
per sim/clock message, with that clock's tick, on its sim_time (`node.set_clock`), never
the wall clock, so a run repeats. A tick is stepped once its whole state is in and as many
commands have arrived as the clock's `inputs` says were put (docs/lockstep.md). A resent
tick is answered again with the same command. With `inline` (a lockstep gait, whose clock
callback runs on Zenoh's receiving thread) a tick whose state and commands are all in when
its clock comes is stepped right there, in the callback: the loop's thread is not woken
for it (the wake-up and the hand-over of the GIL cost more than the rest of the hop). A
tick that has to wait for its state or commands, or comes while the loop has clocks to
work through, goes to the loop, which waits as before: the same inputs either way.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable

from ragno.services.gait.state import RobotState

from ragno.msgs.stamps import TimeBase, stamp_s
from ragno.runtime import priority
from ragno.runtime.node import Node

log = logging.getLogger("ragno.gait")
POLL = 0.1  # s: the longest wait, so that a stop or a lockstep clock is noticed
# Real time, in control periods:
STATE_GAP = 1.5  # without a new joint state this long after a tick, tick on the wall clock
WALL_GAP = 1.0  # then on the wall clock at the control rate
MIN_SPACING = 0.8  # a new joint state this soon after a tick waits (at most rate_hz)
GAP_SLACK = 1e-4  # s: a wall-clock tick this close to due is due
TICK_SPREAD = 0.004  # s: the switches and IMU of a joint state's tick are waited this long
SPREAD_POLL = 0.0005  # s
# Lockstep: the sim publishes a tick's state before its clock, but the clock can overtake
# it on a loaded machine, and a message put while the links come up can be lost; answering
# on stale state would make the run depend on the machine. The sim resends the awaited tick
# every `lockstep_resend` (0.5 s): this wait covers a few resends.
STATE_WAIT = 1.5  # s waited for a tick's whole state before answering on older state
STATE_POLL = 0.0002  # s

Step = Callable[[float, int], object]  # step(t, tick)
Arrived = Callable[[], int]  # commands arrived so far
Restart = Callable[[float, float], None]  # on_restart(old latest stamp, new stamp)


class _RealTimeTicks:
    """The real-time rule's memory: the last tick's time, when it ran, what it stepped on."""

    def __init__(self, period: float):
        self.period = period
        self.t = -math.inf  # the last tick's time (it never goes back)
        self.at = -math.inf  # monotonic time of the last tick
        self.stepped: float | None = None  # stamp of the joint state last stepped on
        self.gap = STATE_GAP  # periods to the next wall-clock tick

    def wait(self, now: float) -> float:
        """How long to wait for a state message before looking again."""
        return max(0.0, min(self.at + self.gap * self.period - now, POLL))

    def due(self, fresh: bool, now: float) -> bool:
        """A tick is due: on a new joint state, or on the wall clock without one."""
        since = now - self.at
        if fresh:
            return since >= MIN_SPACING * self.period
        return since >= self.gap * self.period - GAP_SLACK

    def skipped(self, stamp: float) -> int:
        """Robot ticks between the state last stepped on and the one at `stamp` that got
        no command of their own (the gait was busy past their period)."""
        return max(0, round((stamp - self.stepped) / self.period) - 1)

    def tick(self, joints: tuple, now: float, fresh: bool) -> float:
        """The time of a tick now on the latest joint state (msg, arrival monotonic)."""
        msg, arrived = joints
        self.gap = STATE_GAP if fresh else WALL_GAP
        self.t = max(self.t, stamp_s(msg) + now - arrived)
        self.stepped, self.at = stamp_s(msg), now
        return self.t


class ClockPolicy:
    """Runs the ticks: real time until a lockstep clock is seen (or from the start with
    `lockstep`), lockstep from then on."""

    def __init__(
        self,
        node: Node,
        lockstep: bool,
        robot: RobotState,
        on_restart: Restart | None = None,
        arrived: Arrived | None = None,
        take_state: Callable[[], None] | None = None,
        inline: bool = False,
    ):
        self.node, self.robot, self.arrived = node, robot, arrived
        self.take_state = take_state  # lockstep: the state's rings into `robot` (StateRings)
        self.lockstep = lockstep
        self.clocks: queue.Queue = queue.Queue()
        self.inline = inline  # lockstep: a tick that need not wait is stepped in on_clock
        self.inline_ticks = 0  # ticks stepped so, the rest by the loop
        self._ticking = threading.Lock()  # one tick at a time, on either thread
        self._queued = 0  # clocks put for the loop and not yet done: the next waits too
        self._queue_lock = threading.Lock()
        self._handlers: tuple[Step, Callable[[float], None]] | None = None  # (step, resend)
        self._failed: BaseException | None = None  # an inline tick's error, for the loop
        self.stale_state = 0  # lockstep ticks answered on older state
        self.inputs_missing = 0  # commands a clock counted that did not come in time
        self.robot_ticks_skipped = 0  # real time: robot ticks that got no command
        self.timebase = TimeBase()
        self.on_restart = on_restart
        self._last_tick = -1

    def _new_time_base(self, t: float) -> bool:
        """True (and the engine's owner told) when stamp t starts a new robot time base."""
        old = self.timebase.latest
        if not self.timebase.restarted(t):
            return False
        log.warning(
            "the robot's time went back from %.3f s to %.3f s (a new time base: the sim "
            "restarted or another robot source): following it (%d times)",
            old,
            t,
            self.timebase.restarts,
        )
        self.robot.new_time_base()
        if self.on_restart is not None:
            self.on_restart(old, t)
        return True

    def on_clock(self, msg) -> None:
        # A real-time sim's clock is not used: real time runs on the robot's own state.
        if msg.lockstep:
            if not self.lockstep:
                log.info("lockstep clock seen: answering sim/clock ticks from now on")
                priority.relax("gait")
            self.lockstep = True
            if not (self.inline and self._tick_inline(msg)):
                self._queue(msg)

    def _queue(self, msg) -> None:
        with self._queue_lock:
            self._queued += 1
        self.clocks.put(msg)

    def _tick_inline(self, clk) -> bool:
        """Step the clock's tick here, on the receiving thread, if nothing makes it wait:
        the loop has started and has no clock of its own to do, and the tick's state and
        the commands its clock counts are in. False: the loop is to do it."""
        if self._handlers is None or self._failed is not None:
            return False
        with self._queue_lock:
            if self._queued or not self._ticking.acquire(blocking=False):
                return False
        try:
            return self._lockstep_tick(clk, *self._handlers, wait=False)
        except BaseException as exc:  # noqa: BLE001 - the loop raises it, as its own
            self._failed = exc
            self._queue(None)
            return True
        finally:
            self._ticking.release()

    def run(self, step: Step, resend: Callable[[float], None], rate_hz: float) -> None:
        """Tick until the node stops: `step(t, tick)`, or `resend(t)` for a tick asked again."""
        self._handlers = (step, resend)
        while not self.node.stopping:
            if self.lockstep:
                self._run_lockstep(step, resend)
            else:
                self._run_realtime(step, rate_hz)

    # ------------------------------------------------------------------ real time
    def _run_realtime(self, step: Step, rate_hz: float) -> None:
        node, robot = self.node, self.robot
        node.ready()
        rt = _RealTimeTicks(1.0 / rate_hz)
        while not node.stopping and not self.lockstep:
            robot.arrived.wait(rt.wait(time.monotonic()))
            robot.arrived.clear()
            joints = robot.joints()
            if joints is None:
                continue
            if self._new_time_base(stamp_s(joints[0])):
                rt = _RealTimeTicks(1.0 / rate_hz)
            now = time.monotonic()
            fresh = stamp_s(joints[0]) != rt.stepped
            if not rt.due(fresh, now):
                continue
            if fresh:
                self._wait_rest_of_tick(stamp_s(joints[0]), now + TICK_SPREAD)
            if fresh and rt.stepped is not None:
                self.robot_ticks_skipped += rt.skipped(stamp_s(robot.joints()[0]))
            t = rt.tick(robot.joints(), time.monotonic(), fresh)
            node.set_clock(lambda t=t: t)
            step(t, 0)

    def _wait_rest_of_tick(self, stamp: float, until: float) -> None:
        """The switches and IMU of a joint state's tick follow it closely: wait for them
        (until `until`, monotonic)."""
        robot = self.robot
        while time.monotonic() < until:
            if robot.rest_of_tick(stamp):
                return
            robot.arrived.wait(SPREAD_POLL)
            robot.arrived.clear()

    # ------------------------------------------------------------------ lockstep
    def _run_lockstep(self, step: Step, resend: Callable[[float], None]) -> None:
        node = self.node
        node.ready()
        while not node.stopping:
            try:
                clk = self.clocks.get(timeout=POLL)
            except queue.Empty:
                continue
            if self._failed is not None:
                raise self._failed
            with self._ticking:
                self._lockstep_tick(clk, step, resend, wait=True)
            with self._queue_lock:
                self._queued -= 1

    def _lockstep_tick(self, clk, step: Step, resend: Callable[[float], None], wait: bool) -> bool:
        """The clock's tick: stepped once its state and counted commands are in (`wait`:
        waited for, up to STATE_WAIT each; else False at once if they are not), answered
        again if it is the last one repeated. True once done."""
        t = clk.sim_time
        if self._new_time_base(t):
            self._last_tick = -1
        if clk.tick == self._last_tick:
            # the sim resends its first tick until an answer arrives: the same
            # answer, the engine does not step
            resend(t)
            return True
        self.node.set_clock(lambda t=t: t)
        if wait:
            self._wait_state(t)
            self._wait_inputs(t, clk.inputs)
        elif not self._all_in(t, clk.inputs):
            return False
        else:
            self.inline_ticks += 1
        step(t, clk.tick)
        self._last_tick = clk.tick
        return True

    def _all_in(self, t: float, put: int) -> bool:
        """The state of sim time t and the commands a clock counted have all arrived."""
        if self.take_state is not None:
            self.take_state()
        if not self.robot.tick_complete(t):
            return False
        return self.arrived is None or not put or self.arrived() >= put - self.inputs_missing

    def _wait_inputs(self, t: float, put: int) -> None:
        """Wait (up to STATE_WAIT) until the commands the clock says were put have arrived:
        a command comes on its own path (from `ragno run`, the planner, the reflex) and may
        come after the clock of the tick it is due at. Those that do not come in time are
        counted and not waited for again."""
        if self.arrived is None or not put:
            return
        need = put - self.inputs_missing
        end = time.monotonic() + STATE_WAIT
        while (got := self.arrived()) < need:
            if time.monotonic() >= end:
                self.inputs_missing += need - got
                log.warning(
                    "lockstep: %d of the %d commands put by t=%.3f did not arrive within "
                    "%.1f s; going on without them (%d in all)",
                    need - got,
                    put,
                    t,
                    STATE_WAIT,
                    self.inputs_missing,
                )
                return
            time.sleep(STATE_POLL)

    def _wait_state(self, t: float) -> None:
        """Wait (up to STATE_WAIT) for the state of sim time t; after that go on, and say so."""
        end = time.monotonic() + STATE_WAIT
        while True:
            if self.take_state is not None:
                self.take_state()
            if self.robot.tick_complete(t):
                return
            if time.monotonic() >= end:
                self.stale_state += 1
                log.warning(
                    "lockstep: the state for t=%.3f did not arrive within %.1f s; "
                    "answering on older state (%d times)",
                    t,
                    STATE_WAIT,
                    self.stale_state,
                )
                return
            time.sleep(STATE_POLL)
