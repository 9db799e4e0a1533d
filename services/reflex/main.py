"""The reflex service (layer 3's decision half): turns foot-switch and block events into ReflexEvents.

The firmware (or the sim) blocks a swing leg the instant its switch closes; this
service tells the layers above what happened so they can choose a reaction:
BLOCKED / RELEASED from JointState.blocked, EARLY_CONTACT when a swing foot touches
well before its expected touchdown once its swing is under way (an obstacle; a switch
closing again as the foot leaves the ground is not one), MISSED_CONTACT when a leg enters
stance but its switch stays open past a grace time (a hole). The gait service counts
early and missed contacts to change its strategy (ragno.gait.strategy). Events are
stamped with the stamp of the message that revealed them (sim time in simulation).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from ragno.config import Config, add_config_args, config_from_args, param
from ragno.msgs import ReflexEvent, keys
from ragno.node import Node, NodeOptions, add_node_args, node_options_from_args, run_main

N_LEGS = 6


@dataclass
class ReflexConfig(Config):
    early_margin_s: float = param(0.06, min=0.0, max=1.0,
                                  help="contact earlier than this before touchdown is early")
    missed_grace_s: float = param(0.08, min=0.0, max=1.0,
                                  help="stance without contact for this long is a missed step")
    early_from: float = param(0.15, min=0.0, max=1.0,
                              help="swing progress from which a contact is early (before: "
                                   "the foot leaving the ground)")


class ReflexMonitor:
    """Pure event logic, fed with the latest phase, contacts and blocks; returns events."""

    def __init__(self, cfg: ReflexConfig):
        self.cfg = cfg
        self.blocked = [False] * N_LEGS
        self.swing = [False] * N_LEGS
        self.touchdown_in = [0.0] * N_LEGS
        self.stance_since: list[float | None] = [None] * N_LEGS
        self.contact = [False] * N_LEGS
        self.missed_reported = [False] * N_LEGS
        self.early_reported = [False] * N_LEGS
        self.swing_since: list[float | None] = [None] * N_LEGS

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
            if c and not self.contact[leg] and self.swing[leg] and not self.early_reported[leg] \
                    and self.touchdown_in[leg] > self.cfg.early_margin_s \
                    and self._progress(leg, t) >= self.cfg.early_from:
                self.early_reported[leg] = True
                events.append((leg, ReflexEvent.KIND_EARLY_CONTACT,
                               f"contact {self.touchdown_in[leg]:.3f} s before touchdown"))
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
                events.append((leg, ReflexEvent.KIND_MISSED_CONTACT,
                               f"no ground {t - since:.3f} s after touchdown"))
        return events


def main(cfg: ReflexConfig, opts: NodeOptions) -> int:
    with Node("reflex", opts, params=cfg) as node:
        monitor = ReflexMonitor(cfg)
        pub = node.publisher(keys.REFLEX_EVENTS)
        counts = {"events": 0}
        node.add_stat("events", lambda: counts["events"])

        def emit(events, t: float | None = None) -> None:
            for leg, kind, detail in events:
                pub.put(ReflexEvent(leg=leg, kind=kind, detail=detail), stamp=t)
                counts["events"] += 1
                node.log.info("leg %d: %s (%s)", leg, ReflexEvent.Kind.Name(kind), detail)

        def stamp(msg) -> float:
            return msg.header.stamp.ToNanoseconds() * 1e-9

        node.subscribe(keys.STATE_JOINTS,
                       lambda m: emit(monitor.on_blocked(list(m.blocked)), stamp(m)))
        node.subscribe(keys.GAIT_PHASE,
                       lambda m: emit(monitor.on_phase(list(m.legs), stamp(m)), stamp(m)))
        node.subscribe(keys.STATE_CONTACTS,
                       lambda m: emit(monitor.on_contacts(list(m.contact), stamp(m)), stamp(m)))

        def on_params(new: Config) -> None:
            monitor.cfg = new

        node.on_params(on_params)
        node.spin()
    return 0


def register(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser, ReflexConfig)
    add_node_args(parser)


def run(args: argparse.Namespace) -> int:
    return run_main(lambda: main(config_from_args(ReflexConfig, "reflex", args),
                                 node_options_from_args(args)))
