"""The reflex's phase aligner: each switch reading judged against the phase the robot executed.

JointState.command_seq (same stamp as the reading) names the cmd/joints the robot had
applied, whose stamp is that of its gait/phase; phases are held until a reading shows the
robot has got to them. In real time the robot runs behind the gait, and judged against
the latest phase every liftoff would look early and every touchdown missed. Without
command_seq (or before the first command) phases are taken as they arrive.
"""

from __future__ import annotations

import threading
from collections import deque

from ragno.services.reflex.monitor import ReflexMonitor

from ragno.msgs.stamps import TimeBase

# Remembered so a late reading still finds its command and phase (a few seconds at 50 Hz);
# past the bound the older half is forgotten.
KEEP_COMMANDS, KEEP_READINGS, KEEP_PHASES = 400, 200, 200
STAMP_EPS_S = 1e-6  # a phase stamped with its command's stamp, up to rounding


class PhaseAligner:
    """Feeds a ReflexMonitor the gait phase the robot was executing at each switch
    reading. Thread-safe: Zenoh calls back on several threads."""

    def __init__(self, monitor: ReflexMonitor):
        self.monitor = monitor
        self.lock = threading.Lock()
        self.cmd_t: dict[int, float] = {}  # cmd/joints seq -> stamp
        self.applied: dict[float, int] = {}  # state stamp -> command_seq
        self.latest_seq = 0
        self.phases: deque = deque(maxlen=KEEP_PHASES)  # (stamp, legs) not yet reached
        self.timebase = TimeBase()

    def _new_time_base(self) -> None:
        """The gait's clock restarted (the robot's did): phases, commands and readings of
        the old clock would hold every new phase back; the monitor starts afresh."""
        self.cmd_t.clear()
        self.applied.clear()
        self.phases.clear()
        self.latest_seq = 0
        self.monitor.reset()

    def on_command(self, seq: int, t: float) -> None:
        with self.lock:
            self.cmd_t[seq] = t
            if len(self.cmd_t) > KEEP_COMMANDS:
                for k in list(self.cmd_t)[: KEEP_COMMANDS // 2]:
                    del self.cmd_t[k]

    def on_joints(self, blocked, command_seq: int, t: float) -> list:
        with self.lock:
            if command_seq:
                self.applied[t] = command_seq
                self.latest_seq = command_seq
                if len(self.applied) > KEEP_READINGS:
                    for k in list(self.applied)[: KEEP_READINGS // 2]:
                        del self.applied[k]
            return self.monitor.on_blocked(blocked)

    def on_phase(self, legs, t: float) -> list:
        with self.lock:
            if self.timebase.restarted(t):
                self._new_time_base()
            if not self.latest_seq:  # nothing to align with: as it comes
                return self.monitor.on_phase(legs, t)
            self.phases.append((t, legs))
            return []

    def on_contacts(self, contact, t: float) -> list:
        with self.lock:
            events = []
            seq = self.applied.get(t, self.latest_seq)
            t_cmd = self.cmd_t.get(seq) if seq else None
            if t_cmd is None:  # unknown: the phases so far
                t_cmd = self.phases[-1][0] if self.phases else None
            while self.phases and t_cmd is not None and self.phases[0][0] <= t_cmd + STAMP_EPS_S:
                ts, legs = self.phases.popleft()
                events += self.monitor.on_phase(legs, ts)
            t_read = t if t_cmd is None else min(t, t_cmd + self.monitor.cfg.control_period_s)
            return events + self.monitor.on_contacts(contact, t_read)
