"""The reflex's inputs in the two time modes: as they come (real time), or in tick order (lockstep).

Lockstep (`--lockstep`, a lockstep party of the sim: services/sim/parties.py): the ticks
come out of `TickOrder` whole and oldest first; each tick's events are stamped LAG_S after
it, and the gait holds them for that tick, then the tick is acknowledged on sim/ack with
`until` = the tick + LAG_S, so the sim does not step from that time before the reflex has
judged the tick, and `sent` = the events put so far, so the gait does not step a tick
before it has them (docs/lockstep.md). The events of tick t so act at tick t + LAG_S in
every run, whatever the machine's load.
"""

from __future__ import annotations

import threading

from ragno.services.reflex.ticks import TickOrder

from ragno.msgs import LockstepAck, keys
from ragno.msgs.stamps import stamp_s

# Two control ticks: the events have a full sim-gait round trip to reach the gait before
# the tick they are stamped for (the planner's velocity has the same slack).
LAG_S = 0.04


def realtime(node, align, emit) -> None:
    """Each message judged as it arrives; events stamped with the message's stamp."""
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


def judge_tick(align, t: float, msgs: dict) -> list:
    """One tick's messages into the aligner in the robot's order; its events."""
    events = []
    if "joints" in msgs:
        blocked, seq = msgs["joints"]
        events += align.on_joints(blocked, seq, t)
    if "contacts" in msgs:
        events += align.on_contacts(msgs["contacts"], t)
    if "command" in msgs:
        align.on_command(msgs["command"], t)
    if "phase" in msgs:
        events += align.on_phase(msgs["phase"], t)
    return events


def lockstep(node, align, emit, sent) -> TickOrder:
    """Ticks in order, judged, their events stamped LAG_S later, each acknowledged with
    `sent()`, the events put so far."""
    order = TickOrder()
    ack_pub = node.publisher(keys.LOCKSTEP_ACK)
    # The callbacks run on several Zenoh threads: one at a time, so that the ticks' events
    # and acknowledgements go out in tick order, each acknowledgement after its events.
    one_at_a_time = threading.Lock()

    def put(kind: str, m, payload) -> None:
        with one_at_a_time:
            for t, msgs in order.put(kind, stamp_s(m), payload):
                emit(judge_tick(align, t, msgs), t + LAG_S)
                ack = LockstepAck(party="reflex", until=t + LAG_S, sent=sent())
                ack_pub.put(ack, stamp=t)

    node.subscribe(keys.CMD_JOINTS, lambda m: put("command", m, m.header.seq))
    node.subscribe(keys.STATE_JOINTS, lambda m: put("joints", m, (list(m.blocked), m.command_seq)))
    node.subscribe(keys.GAIT_PHASE, lambda m: put("phase", m, list(m.legs)))
    node.subscribe(keys.STATE_CONTACTS, lambda m: put("contacts", m, list(m.contact)))
    return order
