"""Lockstep parties: services beside the gait (planner, reflex, vision) the sim waits for.

In lockstep the sim advances when the gait answered the tick; a service that acts on the
robot's state or camera frames beside the gait would otherwise run on its own wall clock
and see the run at a machine-dependent point. A party acknowledges on `sim/ack`
(`LockstepAck`: its name, the sim time it consumed as the stamp, `until`):

- `until > 0`: it has acted on everything up to the stamp and needs no tick before
  `until` (the planner: its next planning tick; the reflex: two ticks on, its events'
  tick). The sim does not step from a tick whose
  time reaches `until` before a newer acknowledgement.
- `until == 0`: it acts on camera frames; the sim does not step past a frame it published
  before the party acknowledged that frame's stamp (vision).

Before a party's first acknowledgement the sim waits for ever (it may start late: sim
time stays where it is); after that, `lockstep_party_timeout` wall seconds (30) without
one logs a warning, is counted (`party_timeouts`) and the sim goes on.

A party that commands the gait (the reflex's events, the planner's velocities) says in
`sent` how many commands it has put so far, each before the acknowledgement; the sim adds
them up into each tick's `Clock.inputs`, and the gait steps no tick before it has
received as many (docs/lockstep.md): a command travels on its own path and may come
after the clock it must be read at.
"""

from __future__ import annotations

import logging
import struct

log = logging.getLogger("ragno.sim")
EPS = 1e-6  # s: stamps pass through nanoseconds
ACK = struct.Struct("<ddQ")  # stamp, until, sent (then the party's name), physics socket


def party_names(spec: str) -> tuple[str, ...]:
    """`planner,vision` -> ('planner', 'vision'); empty: none."""
    return tuple(sorted({p.strip() for p in spec.split(",") if p.strip()}))


class Parties:
    """The latest acknowledgement of each party and whether a tick may be stepped."""

    def __init__(self, names: tuple[str, ...]):
        self.acks: dict[str, tuple[float, float] | None] = dict.fromkeys(names)
        self._sent: dict[str, int] = dict.fromkeys(names, 0)
        self.frame_time = -1.0  # sim time of the last camera frame published
        self.timeouts = 0

    def __bool__(self) -> bool:
        return bool(self.acks)

    def take(self, party: str, stamp: float, until: float, sent: int = 0) -> None:
        """One acknowledgement (unknown parties are ignored; older ones change nothing)."""
        if party not in self.acks:
            return
        old = self.acks[party]
        if old is None or stamp >= old[0] - EPS:
            self.acks[party] = (stamp, until)
        # acknowledgements may come out of order; the count only grows
        self._sent[party] = max(self._sent[party], sent)

    def sent(self) -> int:
        """Commands for the gait the parties have put, by their acknowledgements so far."""
        return sum(self._sent.values())

    def started(self) -> bool:
        """Every party has acknowledged at least once."""
        return all(a is not None for a in self.acks.values())

    def waiting(self, t: float) -> list[str]:
        """The parties the sim must still hear from before stepping from tick time t."""
        out = []
        for name, ack in self.acks.items():
            if ack is None:
                out.append(name)
            elif ack[1] > 0:
                if ack[1] <= t + EPS:
                    out.append(name)
            elif self.frame_time >= 0 and ack[0] < self.frame_time - EPS:
                out.append(name)
        return out
