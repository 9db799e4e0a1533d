"""The gait's commands: velocity, gait, settings and reflex events, applied at their tick.

The callbacks queue them; the loop applies them to the engine at the start of a tick. In
lockstep a command stamped later than the tick (a scripted timeline, `ragno run`) is held
until its tick, so it acts at the same tick however fast the machine is; and the tick
waits until as many commands have arrived as its clock says were put (`arrived`,
docs/lockstep.md), so a command that took longer on its way than the clock still acts at
its tick. A command the engine refuses is logged and counted, never fatal.
"""

from __future__ import annotations

import heapq
import logging
import queue

from ragno.config import ConfigError
from ragno.gait import GaitEngine, GaitSettings, pattern
from ragno.gait.settings import changes_from_gait_params
from ragno.gait.strategy import AUTO, EARLY, MISSED
from ragno.msgs import GaitCommand, GaitType, ReflexEvent, keys
from ragno.msgs.stamps import stamp_s
from ragno.runtime.node import Node

log = logging.getLogger("ragno.gait")
ACTION_NAMES = {
    GaitCommand.ACTION_WALK: "walk",
    GaitCommand.ACTION_STAND: "stand",
    GaitCommand.ACTION_SIT: "sit",
    GaitCommand.ACTION_STOP: "stop",
}
# Settings the running loop was started with (its rate, its time mode): a change would read
# back as made and do nothing, so it is refused; they take a restart of the service.
FIXED_WHILE_RUNNING = ("rate_hz", "lockstep")
REFLEX_KINDS = {ReflexEvent.KIND_EARLY_CONTACT: EARLY, ReflexEvent.KIND_MISSED_CONTACT: MISSED}
# Real time: velocity commands are taken on this grid (vx, vy m/s; wz rad/s), so that a
# planner's continuously varying commands share the stride limiter's cached answer: a new
# command costs a whole cycle's evaluation, and too many of them make ticks late. Lockstep
# takes commands as they are (the tick waits for the gait anyway).
VELOCITY_GRID = (0.005, 0.005, 0.02)
# Never held for a later tick: settings have no stamp on the stack's clock.
NEVER_HELD = ("settings",)
DUE_TOL = 1e-9  # s: a command stamped at the tick's time is due at that tick
# A lockstep reflex (a party of the sim) stamps its events for the tick they act at, a few
# ticks ahead; one stamped further ahead is on another clock: it counts at once.
REFLEX_HOLD_MAX_S = 0.5


def _without_header(msg: GaitCommand) -> bytes:
    """A gait command's content (action, gait, params), to recognise a repeat."""
    body = GaitCommand()
    body.CopyFrom(msg)
    body.ClearField("header")
    return body.SerializeToString(deterministic=True)


class Commands:
    """The command queue and what each kind of command does to the engine."""

    def __init__(self, node: Node, engine: GaitEngine):
        self.node, self.engine = node, engine
        # velocity and gait commands wait in Zenoh's rings (a flood costs no GIL); reflex
        # events and settings, rare and never flooded by a commander, in the queue
        self.rings = (
            ("velocity", node.ring(keys.CMD_VELOCITY)),
            ("gait", node.ring(keys.CMD_GAIT)),
        )
        self.inbox: queue.Queue = queue.Queue()
        self._held: list = []  # lockstep: (stamp, arrival order, kind, msg) for a later tick
        self._held_seq = 0
        self.rejected = 0
        self.reflex_events = 0
        self.received = 0  # velocity and gait commands (a flood shows here)
        self.reflex_arrived = 0  # every reflex/events message, of any kind
        self.coalesced = 0  # velocities replaced by a later one due at the same tick
        self.repeated = 0  # gait commands identical to the one applied before: no-ops
        self._last_gait: tuple | None = None  # (content, settings, action) after it

    def new_engine(self, engine: GaitEngine) -> None:
        """A new robot time base: commands held for the old clock's ticks are dropped."""
        self.engine = engine
        self._held.clear()
        self._last_gait = None

    # ------------------------------------------------------------------ callbacks
    def on_reflex(self, msg) -> None:
        self.reflex_arrived += 1  # one writer (this callback), read by the loop
        if msg.kind in REFLEX_KINDS:
            self.inbox.put(("reflex", msg))

    def on_params(self, new: GaitSettings) -> None:
        """A params query's settings (ConfigError: the query is answered with it)."""
        running = self.engine.pending_settings
        fixed = [k for k in FIXED_WHILE_RUNNING if getattr(new, k) != getattr(running, k)]
        if fixed:
            raise ConfigError(
                f"{', '.join(fixed)} cannot change while the gait runs (the loop was started "
                "with it): restart the gait service with the new value"
            )
        self.engine.check(new)
        self.inbox.put(("settings", new))

    # ------------------------------------------------------------------ the loop's side
    def arrived(self) -> int:
        """Commands arrived so far (velocity, gait, reflex events; valid or not): what a
        lockstep clock's `inputs` is compared with. Takes the rings' messages in."""
        self._take_rings()
        return sum(ring.taken for _, ring in self.rings) + self.reflex_arrived

    def _take_rings(self) -> None:
        for kind, ring in self.rings:
            for msg in ring.drain():
                self.received += 1
                self.inbox.put((kind, msg))

    def apply_due(self, t: float, lockstep: bool) -> None:
        """Apply every queued command due at tick time t; hold (lockstep) the later ones.

        Of the velocities due at one tick only the last is applied (each replaces the one
        before): a flood of them costs the tick its queue, not an engine call each."""
        velocity = None
        self._take_rings()
        while True:
            try:
                kind, msg = self.inbox.get_nowait()
            except queue.Empty:
                break
            if lockstep and kind not in NEVER_HELD and self._later(kind, stamp_s(msg), t):
                heapq.heappush(self._held, (stamp_s(msg), self._held_seq, kind, msg))
                self._held_seq += 1
                continue
            if kind == "velocity":
                self.coalesced += velocity is not None
                velocity = msg
                continue
            self._apply(kind, msg, t, lockstep)
        if velocity is not None:
            self._apply("velocity", velocity, t, lockstep)
        while self._held and self._held[0][0] <= t + DUE_TOL:
            _, _, kind, msg = heapq.heappop(self._held)
            self._apply(kind, msg, t, lockstep)

    @staticmethod
    def _later(kind: str, stamp: float, t: float) -> bool:
        """Held for a later tick: stamped after t (a reflex event: not too far after)."""
        if kind == "reflex" and stamp > t + REFLEX_HOLD_MAX_S:
            return False
        return stamp > t + DUE_TOL

    def _apply(self, kind: str, msg, t: float, lockstep: bool) -> None:
        try:
            if kind == "velocity":
                self._velocity(msg, lockstep)
            elif kind == "gait":
                self._gait(msg)
            elif kind == "reflex":
                self._reflex(msg, t)
            elif kind == "settings":
                self._settings(msg)
        except (ConfigError, ValueError) as exc:
            self.rejected += 1
            log.warning("rejected a %s command: %s", kind, exc)
        # the params queryable shows what the engine runs (gait commands change it too)
        self.node.params = self.engine.pending_settings

    def _velocity(self, msg, lockstep: bool) -> None:
        v = (msg.vx, msg.vy, msg.wz)
        if not lockstep:
            v = tuple(round(x / g) * g for x, g in zip(v, VELOCITY_GRID, strict=True))
        self.engine.set_velocity(*v)

    def _gait(self, msg: GaitCommand) -> None:
        if msg.gait == GaitType.GAIT_AUTO:
            gait = AUTO
        else:
            gait = None if msg.gait == GaitType.GAIT_UNSPECIFIED else pattern(msg.gait).name
        changes = {}
        if msg.HasField("params"):
            changes = changes_from_gait_params(msg.params, gait or self.engine.s.gait)
        if msg.action != GaitCommand.ACTION_NONE and msg.action not in ACTION_NAMES:
            raise ValueError(
                f"unknown action {msg.action}; known: "
                + ", ".join(f"{v} ({n})" for v, n in ACTION_NAMES.items())
            )
        action = ACTION_NAMES.get(msg.action)
        # the same command on the same engine state (settings, action) changes nothing:
        # not applied nor logged, so a flood of repeats is cheap
        key = (_without_header(msg), self.engine.pending_settings, self.engine.action)
        if key == self._last_gait:
            self.repeated += 1
            return
        self.engine.command(action, gait, changes)
        self._last_gait = (key[0], self.engine.pending_settings, self.engine.action)
        log.info(
            "gait command: %s%s%s",
            action or "-",
            f", gait {gait}" if gait else "",
            f", {changes}" if changes else "",
        )

    def _reflex(self, msg, t: float) -> None:
        # counted at its tick (lockstep party) or the one it arrives on; the engine's own
        # foot-switch events are exact
        self.reflex_events += 1
        kind = REFLEX_KINDS[msg.kind]
        if self.engine.observe_reflex(t, int(msg.leg), kind):
            log.info("t=%.2f: reflex: leg %d %s (%s)", t, msg.leg, kind, msg.detail)

    def _settings(self, new: GaitSettings) -> None:
        pending = self.engine.pending_settings
        self.engine.update({k: v for k, v in new.to_dict().items() if getattr(pending, k) != v})
