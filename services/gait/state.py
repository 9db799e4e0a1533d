"""The robot's state as a gait tick reads it: the latest joints, switches and IMU, as Sensors.

The Zenoh callbacks keep the latest message of each kind with its arrival time; the loop
thread reads them. A switch reading is judged against the plan of the command the robot
was executing when it was read (`Sensors.plan_t`): JointState.command_seq names that
command, and the stamps of the commands sent give its time.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ragno.gait import Sensors
from ragno.gait.patterns import N_LEGS
from ragno.msgs import keys
from ragno.msgs.stamps import stamp_s
from ragno.runtime.node import Node

# Only the last few ticks are looked up; a table past its bound loses its older half.
APPLIED_KEPT = 200  # state stamp -> the command_seq the robot was executing then
SENT_KEPT = 400  # cmd/joints seq -> its stamp
SAME_STAMP = 1e-9  # s: the messages of one robot tick carry the same stamp
GYRO_GAP = 0.2  # s: a longer gap between two IMU readings (a stall) is not integrated
CLOCK_TOL = 1e-6  # s: a state stamp at a clock's sim_time (both through nanoseconds)
# Lockstep: each key's messages Zenoh holds until the loop takes them (a tick's one, its
# resends; more only from a sender outside the contract, the oldest then dropped)
STATE_RING = 64


def _trim(table: dict, bound: int) -> None:
    """Drop the older half of a table once it outgrows `bound` (insertion order is age)."""
    if len(table) > bound:
        for k in list(table)[: bound // 2]:
            del table[k]


class RobotState:
    """The latest state messages, each as (message, arrival monotonic); `arrived` is set
    whenever one comes in."""

    def __init__(self):
        self._lock = threading.Lock()
        self.arrived = threading.Event()
        self._joints: tuple | None = None
        self._contacts: tuple | None = None
        self._imu: tuple | None = None
        self._applied: dict[float, int] = {}  # state stamp -> command_seq
        self._sent: dict[int, float] = {}  # cmd/joints seq -> its stamp
        self.lag_ms = 0.0  # latest switch reading's stamp - its command's stamp
        # real time: the gyro integrated over every IMU reading since the last tick read it
        # (each reading is the mean over its control period), so a tick that comes late
        # (the robot ticks the gait skipped) still gets the turn of all of them
        self._gyro_sum = 0.0  # rad
        self._gyro_span = 0.0  # s of robot time
        self._gyro_read = False  # a tick has read it: readings before the first are not
        # the gait's (the robot stood while the service started: only the gyro's bias)

    # ------------------------------------------------------------------ callbacks
    def on_joints(self, msg) -> None:
        with self._lock:
            self._joints = (msg, time.monotonic())
            if msg.command_seq:
                self._applied[stamp_s(msg)] = msg.command_seq
                _trim(self._applied, APPLIED_KEPT)
        self.arrived.set()

    def on_contacts(self, msg) -> None:
        self._latest("_contacts", msg)

    def on_imu(self, msg) -> None:
        with self._lock:
            if self._imu is not None:
                span = stamp_s(msg) - stamp_s(self._imu[0])
                if 0.0 < span <= GYRO_GAP and self._gyro_read:
                    self._gyro_sum += msg.gyro_z * span
                    self._gyro_span += span
            self._imu = (msg, time.monotonic())
        self.arrived.set()

    def _latest(self, slot: str, msg) -> None:
        with self._lock:
            setattr(self, slot, (msg, time.monotonic()))
        self.arrived.set()

    def new_time_base(self) -> None:
        """The robot's clock restarted: the tables keyed by the old clock's stamps go."""
        with self._lock:
            self._applied.clear()
            self._sent.clear()
            self._gyro_sum = self._gyro_span = 0.0

    # ------------------------------------------------------------------ the loop's side
    def sent(self, seq: int, t: float) -> None:
        """cmd/joints number `seq` went out stamped t."""
        self._sent[seq] = t
        _trim(self._sent, SENT_KEPT)

    def joints(self) -> tuple | None:
        """The latest joint state and its arrival (monotonic), None before the first."""
        with self._lock:
            return self._joints

    def rest_of_tick(self, stamp: float) -> bool:
        """True once the switches and IMU (those that exist) are of `stamp` or later."""
        with self._lock:
            rest = (self._contacts, self._imu)
        return all(r is None or stamp_s(r[0]) >= stamp - SAME_STAMP for r in rest)

    def tick_complete(self, t: float) -> bool:
        """True once the joint state, the switches and the IMU are all of sim time t.

        All three, from the first tick on: a lockstep robot (the sim, hil's bridge) sends
        the three every tick, and a tick stepped without one of them (its first message
        lost while the links came up, or still on its way) is stepped on other inputs than
        the same tick of another run."""
        with self._lock:
            slots = (self._joints, self._contacts, self._imu)
        return all(s is not None and stamp_s(s[0]) >= t - CLOCK_TOL for s in slots)

    def sensors(self, t: float, lockstep: bool, timeout: float) -> Sensors:
        """The engine's inputs at tick time t. Joint state older than `timeout` (on sim time
        in lockstep, since its arrival in real time) is not ok; so in real time is the IMU.
        In real time the gyro is the mean over the IMU readings since the last call
        (`gyro_dt` their robot time; 0 when none came): it is read once a tick."""
        with self._lock:
            joints, contacts, imu = self._joints, self._contacts, self._imu
            gyro_sum, gyro_span = self._gyro_sum, self._gyro_span
            if not lockstep:
                self._gyro_sum = self._gyro_span = 0.0
                self._gyro_read = True
        s = Sensors(realtime=not lockstep)
        if joints is not None:
            msg, arrived = joints
            age = (t - stamp_s(msg)) if lockstep else (time.monotonic() - arrived)
            s.state_ok = age <= timeout
            # arrays from a list copy of each field: numpy iterating protobuf's container
            # itself costs two to three times more, on every tick's path
            s.joints = np.array(msg.position[:], dtype=float)
            if len(msg.blocked) == N_LEGS:
                s.blocked = np.array(msg.blocked[:], dtype=bool)
        else:
            s.state_ok = False
        if contacts is not None:
            s.contacts = np.array(contacts[0].contact[:], dtype=bool)
            s.plan_t = self._plan_time(contacts[0])
        if imu is not None and (lockstep or time.monotonic() - imu[1] <= timeout):
            s.tilt = (imu[0].roll, imu[0].pitch)
            s.gyro_z = imu[0].gyro_z
            if not lockstep:
                # one reading a tick in lockstep (the tick's dt); in real time all since
                s.gyro_dt = gyro_span
                if gyro_span > 0.0:
                    s.gyro_z = gyro_sum / gyro_span
        return s

    def _plan_time(self, contacts_msg) -> float | None:
        """Stamp of the command in effect when these switches were read (the joint state
        of the same stamp names it; else the latest joint state's), None if unknown."""
        ts = stamp_s(contacts_msg)
        with self._lock:
            seq = self._applied.get(ts)
            if seq is None and self._joints is not None:
                seq = self._joints[0].command_seq
        t_cmd = self._sent.get(seq) if seq else None
        if t_cmd is not None:
            self.lag_ms = 1000 * (ts - t_cmd)
        return t_cmd


class StateRings:
    """Lockstep: the state messages (joints, switches, IMU) kept in Zenoh's rings until the
    loop takes them into the RobotState (`take`, in arrival order), instead of a Python
    callback thread woken for each: a lockstep tick waits for its state anyway, and the sim
    puts it before the tick's clock on the same link, so it is in the rings when the clock
    comes; `take` then decodes and validates it on the loop's thread."""

    def __init__(self, node: Node, robot: RobotState, capacity: int = STATE_RING):
        self._feeds = (
            (node.ring(keys.STATE_JOINTS, capacity), robot.on_joints),
            (node.ring(keys.STATE_CONTACTS, capacity), robot.on_contacts),
            (node.ring(keys.STATE_IMU, capacity), robot.on_imu),
        )

    def take(self) -> None:
        """What has arrived, into the RobotState."""
        for ring, feed in self._feeds:
            for msg in ring.drain():
                feed(msg)

    @property
    def full(self) -> int:
        """Drains that found a ring full (messages may have been dropped)."""
        return sum(ring.full for ring, _ in self._feeds)
