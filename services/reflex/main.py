"""The reflex service (layer 3's decision half): foot-switch and block events as ReflexEvents.

The firmware (or the sim) blocks a swing leg the instant its switch closes; this service
tells the layers above what happened (`monitor.py`), judging each switch reading against
the gait phase the robot executed (`align.py`), so they can choose a reaction: the gait
counts early and missed contacts to change its strategy (ragno.gait.strategy). Events
carry the stamp of the message that revealed them (sim time in simulation); with
`--lockstep` the inputs are taken in tick order and acknowledged (`inputs.py`).
"""

from __future__ import annotations

from dataclasses import dataclass

from ragno.services.reflex import inputs
from ragno.services.reflex.align import PhaseAligner
from ragno.services.reflex.monitor import ReflexMonitor

from ragno.config import Settings, param
from ragno.msgs import ReflexEvent, keys
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions
from ragno.runtime.priority import CONTROL
from ragno.runtime.service import entry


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
    lockstep: bool = param(
        False,
        help="judge the inputs in tick order, stamp events two ticks later and acknowledge "
        "each tick on sim/ack (a lockstep party of the sim)",
    )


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

        if cfg.lockstep:
            order = inputs.lockstep(node, align, emit, sent=lambda: pub.seq)
            node.add_stat("ticks_incomplete", lambda: order.incomplete)
        else:
            inputs.realtime(node, align, emit)

        def on_params(new: Settings) -> None:
            monitor.cfg = new

        node.on_params(on_params)
        node.spin()
    return 0


register, run = entry("reflex", ReflexSettings, main, priority=CONTROL)
