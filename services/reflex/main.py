"""The reflex service (layer 3's decision half): turns foot-switch and block events into ReflexEvents.

The firmware (or the sim) blocks a swing leg the instant its switch closes; this
service tells the layers above what happened so they can choose a reaction:
BLOCKED / RELEASED from JointState.blocked, EARLY_CONTACT when a swing foot touches
well before its expected touchdown once its swing is under way (an obstacle; a switch
closing again as the foot leaves the ground is not one; the switch must stay closed for
`persist_s`), MISSED_CONTACT when a leg enters stance but its switch stays open past a
grace time (a hole). The gait service counts early and missed contacts to change its
strategy (ragno.gait.strategy). Events are stamped with the stamp of the message that
revealed them (sim time in simulation).

Each switch reading is judged against the gait phase the robot was executing when it was
read, not the latest one: JointState.command_seq (same stamp as the reading) names the
cmd/joints the robot had applied, whose stamp is that of its gait/phase; phases are
held until a reading shows the robot has got to them. In real time the robot runs
40-120 ms behind the gait, and judged against the latest phase every liftoff looked
early and every touchdown missed. Without command_seq (or before the first command)
phases are taken as they arrive.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

from ragno.config import Settings, param
from ragno.msgs import ReflexEvent, keys
from ragno.msgs.stamps import stamp_s
from ragno.runtime.node import Node, NodeOptions
from ragno.runtime.service import entry

N_LEGS = 6


@dataclass
class ReflexSettings(Settings):
    early_margin_s: float = param(
        0.06, min=0.0, max=1.0, help="contact earlier than this before touchdown is early"
    )
    missed_grace_s: float = param(
        0.08, min=0.0, max=1.0, help="stance without contact for this long is a missed step"
    )
    early_from: float = param(
        0.15,
        min=0.0,
        max=1.0,
        help="swing progress from which a contact is early (before: the foot leaving the ground)",
    )
    persist_s: float = param(
        0.02,
        min=0.0,
        max=0.5,
        help="an early contact's switch stays closed this long (a bounce is none)",
    )
    control_period_s: float = param(
        0.02,
        min=0.001,
        max=1.0,
        help="the robot's control period: a reading stands for this long after its command's phase",
    )


class ReflexMonitor:
    """Pure event logic, fed with the latest phase, contacts and blocks; returns events."""

    def __init__(self, cfg: ReflexSettings):
        self.cfg = cfg
        self.blocked = [False] * N_LEGS
        self.swing = [False] * N_LEGS
        self.touchdown_in = [0.0] * N_LEGS
        self.stance_since: list[float | None] = [None] * N_LEGS
        self.contact = [False] * N_LEGS
        self.missed_reported = [False] * N_LEGS
        self.early_reported = [False] * N_LEGS
        self.swing_since: list[float | None] = [None] * N_LEGS
        self.pending: list[tuple[float, str] | None] = [None] * N_LEGS  # early, to confirm

    def on_blocked(self, blocked) -> list[tuple[int, int, str]]:
        events = []
        for leg in range(min(N_LEGS, len(blocked))):
            if blocked[leg] != self.blocked[leg]:
                kind = ReflexEvent.KIND_BLOCKED if blocked[leg] else ReflexEvent.KIND_RELEASED
                events.append((leg, kind, "firmware block" if blocked[leg] else "block cleared"))
                self.blocked[leg] = bool(blocked[leg])
        return events

    def on_phase(self, legs, t: float) -> list[tuple[int, int, str]]:
        events = []
        for leg, ph in enumerate(legs[:N_LEGS]):
            if ph.swing and not self.swing[leg]:
                self.early_reported[leg] = False
                self.stance_since[leg] = None
                self.swing_since[leg] = t
            if not ph.swing and self.swing[leg]:
                self.stance_since[leg] = t
                self.missed_reported[leg] = False
            self.swing[leg], self.touchdown_in[leg] = ph.swing, ph.touchdown_in
        events += self._check_missed(t)
        return events

    def on_contacts(self, contact, t: float) -> list[tuple[int, int, str]]:
        events = []
        for leg in range(min(N_LEGS, len(contact))):
            c = bool(contact[leg])
            pend = self.pending[leg]
            if (
                c
                and not self.contact[leg]
                and self.swing[leg]
                and not self.early_reported[leg]
                and self.touchdown_in[leg] > self.cfg.early_margin_s
                and self._progress(leg, t) >= self.cfg.early_from
            ):
                self.pending[leg] = (t, f"contact {self.touchdown_in[leg]:.3f} s before touchdown")
            elif not c:
                self.pending[leg] = None  # a bounce: opened again
            elif pend is not None and t >= pend[0] + self.cfg.persist_s - 1e-9:
                self.pending[leg] = None
                self.early_reported[leg] = True
                events.append((leg, ReflexEvent.KIND_EARLY_CONTACT, pend[1]))
            if c and not self.swing[leg]:
                # found its ground: the switch opening later in this stance (the foot
                # unloading before its liftoff) is no hole
                self.stance_since[leg] = None
            self.contact[leg] = c
        events += self._check_missed(t)
        return events

    def _progress(self, leg: int, t: float) -> float:
        """Swing progress 0..1 of `leg` (1 if its start was not seen)."""
        since = self.swing_since[leg]
        if since is None:
            return 1.0
        done = max(0.0, t - since)
        total = done + self.touchdown_in[leg]
        return done / total if total > 0 else 1.0

    def _check_missed(self, t: float) -> list[tuple[int, int, str]]:
        events = []
        for leg in range(N_LEGS):
            since = self.stance_since[leg]
            if since is None or self.contact[leg] or self.missed_reported[leg]:
                continue
            if t - since > self.cfg.missed_grace_s:
                self.missed_reported[leg] = True
                events.append(
                    (
                        leg,
                        ReflexEvent.KIND_MISSED_CONTACT,
                        f"no ground {t - since:.3f} s after touchdown",
                    )
                )
        return events


class PhaseAligner:
    """Feeds a ReflexMonitor the gait phase the robot was executing at each switch
    reading (see the module doc). Thread-safe: Zenoh calls back on several threads."""

    def __init__(self, monitor: ReflexMonitor):
        self.monitor = monitor
        self.lock = threading.Lock()
        self.cmd_t: dict[int, float] = {}  # cmd/joints seq -> stamp
        self.applied: dict[float, int] = {}  # state stamp -> command_seq
        self.latest_seq = 0
        self.phases: deque = deque(maxlen=200)  # (stamp, legs) not yet reached

    def on_command(self, seq: int, t: float) -> None:
        with self.lock:
            self.cmd_t[seq] = t
            if len(self.cmd_t) > 400:
                for k in list(self.cmd_t)[:200]:
                    del self.cmd_t[k]

    def on_joints(self, blocked, command_seq: int, t: float) -> list:
        with self.lock:
            if command_seq:
                self.applied[t] = command_seq
                self.latest_seq = command_seq
                if len(self.applied) > 200:
                    for k in list(self.applied)[:100]:
                        del self.applied[k]
            return self.monitor.on_blocked(blocked)

    def on_phase(self, legs, t: float) -> list:
        with self.lock:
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
            while self.phases and t_cmd is not None and self.phases[0][0] <= t_cmd + 1e-6:
                ts, legs = self.phases.popleft()
                events += self.monitor.on_phase(legs, ts)
            t_read = t if t_cmd is None else min(t, t_cmd + self.monitor.cfg.control_period_s)
            return events + self.monitor.on_contacts(contact, t_read)


def main(cfg: ReflexSettings, opts: NodeOptions) -> int:
    with Node("reflex", opts, params=cfg) as node:
        monitor = ReflexMonitor(cfg)
        align = PhaseAligner(monitor)
        pub = node.publisher(keys.REFLEX_EVENTS)
        counts = {"events": 0}
        node.add_stat("events", lambda: counts["events"])

        def emit(events, t: float | None = None) -> None:
            for leg, kind, detail in events:
                pub.put(ReflexEvent(leg=leg, kind=kind, detail=detail), stamp=t)
                counts["events"] += 1
                node.log.info("leg %d: %s (%s)", leg, ReflexEvent.Kind.Name(kind), detail)

        node.subscribe(keys.CMD_JOINTS, lambda m: align.on_command(m.header.seq, stamp_s(m)))
        node.subscribe(
            keys.STATE_JOINTS,
            lambda m: emit(align.on_joints(list(m.blocked), m.command_seq, stamp_s(m)), stamp_s(m)),
        )
        node.subscribe(
            keys.GAIT_PHASE, lambda m: emit(align.on_phase(list(m.legs), stamp_s(m)), stamp_s(m))
        )
        node.subscribe(
            keys.STATE_CONTACTS,
            lambda m: emit(align.on_contacts(list(m.contact), stamp_s(m)), stamp_s(m)),
        )

        def on_params(new: Settings) -> None:
            monitor.cfg = new

        node.on_params(on_params)
        node.spin()
    return 0


register, run = entry("reflex", ReflexSettings, main)
