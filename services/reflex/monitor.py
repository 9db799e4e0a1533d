"""The reflex's event logic: foot switches and firmware blocks against the gait phase.

BLOCKED / RELEASED from JointState.blocked; EARLY_CONTACT when a swing foot touches well
before its expected touchdown once its swing is under way (an obstacle; a switch closing
again as the foot leaves the ground is not one) and the switch stays closed for
`persist_s`; MISSED_CONTACT when a leg enters stance but its switch stays open past a
grace time without having found ground (a hole). Pure: fed the phase, contacts and
blocks, it returns events as (leg, kind, detail).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ragno.msgs import ReflexEvent

if TYPE_CHECKING:
    from ragno.services.reflex.main import ReflexSettings

N_LEGS = 6
TIME_EPS_S = 1e-9  # stamps are sums of periods: a contact held exactly persist_s counts


class ReflexMonitor:
    """Pure event logic, fed with the latest phase, contacts and blocks; returns events."""

    def __init__(self, cfg: ReflexSettings):
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        """Forget every leg's state (a new robot time base: its times are of the old one)."""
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
            elif pend is not None and t >= pend[0] + self.cfg.persist_s - TIME_EPS_S:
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
