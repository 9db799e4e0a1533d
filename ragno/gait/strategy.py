"""Gait strategy on reflex events: repeated early/missed contacts make the walk more cautious.

The paper's third layer blocks a leg on its foot switch and tells the layers above,
which "usually" react by "changing the gait strategy". This is that reaction, pure and
deterministic (time passed in):

* `ContactWatch` turns the foot switches and the swing plan into the same events the
  reflex service (`services/reflex`) publishes on reflex/events: EARLY_CONTACT (a swing
  foot's switch closes more than `early_margin_s` before its planned touchdown, once the
  swing is `early_from` under way — before that it is the foot leaving the ground: an
  obstacle, a step up; the switch has to stay closed for `persist_s`, so a switch
  bouncing as the foot leaves is none) and MISSED_CONTACT (a leg put down whose switch
  stays open for `missed_grace_s`: a hole, a step down). The gait engine runs it on its
  own sensors, so the reaction works (and a lockstep run repeats) without the reflex
  service too. The switches are judged against the plan the robot was executing when
  they were read (the engine passes the plan of the command in effect, at the time the
  reading stands for), not against the gait's present plan: in real time the robot
  runs behind the gait's clock (its state -> command -> next tick pipeline), and against
  the present plan every liftoff would look like an early contact and every touchdown
  like a missed one (`ragno.gait.readings`).
* `StrategyPolicy` counts those events (one per leg, kind and step: the same contact seen
  by the engine and by the reflex service counts once). `strategy_events` of them within
  `strategy_window` seconds raise the caution level by one, up to `strategy_max_level`;
  `strategy_clean_cycles` gait cycles without an event lower it by one. Level k walks
  the k-th more stable gait of tripod -> ripple -> wave from the commanded one, with the
  step height raised by k x `strategy_step_gain` and the commanded speed scaled by
  `strategy_speed_scale`^k. Switching `strategy` off returns to level 0 at once.

* Gait `auto` (the paper's layer 1 choosing the gait by the ground): tripod on flat,
  smooth ground, and the same levels up to wave (`AUTO_MAX_LEVEL`) when the ground is
  irregular, whatever `strategy` says. Besides the contact events (an early contact is a
  foothold higher than planned, a missed one lower: the ground's irregularity where the
  feet meet it), `GroundWatch` turns two body signals into events: BODY_MOTION, the
  filtered inclinometer (the leveler's), averaged over `ROCK_SHORT`, more than
  `AUTO_ROCK_DEG` off its 1 s mean (the body pitched and rolled by the footholds under it;
  the raw accelerometer is not used, its foot impacts reach 8 deg on flat ground, and the
  filtered one still jolts 1.5-1.9 deg for a tick or two at a wave's liftoffs), and
  INCLINE, a support plane steeper than `level_max_deg` (the body can no longer be
  leveled, so its centre of mass shifts towards the downhill feet). Clean cycles bring
  it back towards tripod.

The gait change itself goes through the scheduler's online switch and the engine's
stability guard (`ragno.gait.scheduler`, `ragno.gait.guard`), so the support margin stays
positive through it like through any commanded switch.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ragno.robot.geometry import LEG_NAMES

N_LEGS = 6
EARLY = "early"
MISSED = "missed"
BODY_MOTION = "body-motion"
INCLINE = "incline"
KINDS = (EARLY, MISSED, BODY_MOTION, INCLINE)
BODY = -1  # the "leg" of the body's events
SOURCES = ("reflex", "contacts", "both")
ORDER = ("tripod", "ripple", "wave")  # more stable to the right
AUTO = "auto"  # the gait chosen by the ground: tripod, up to wave
AUTO_MAX_LEVEL = len(ORDER) - 1
AUTO_ROCK_DEG = 1.3  # deg the filtered inclinometer is off its 1 s mean: the body rocks
ROCK_TAU = 1.0  # s, that mean's time constant
# s: the tilt is averaged this long before it is compared with its mean: a body rocked by
# its footholds turns for longer, while the inclinometer's one- or two-tick jolts at a
# wave's liftoffs (1.5-1.9 deg on flat ground, the body itself turned < 0.4 deg) are none
ROCK_SHORT = 0.1
STEP_HEIGHT_MAX = 0.05  # m, the step_height setting's maximum
DEDUP_S = 0.3  # s: one event per leg and kind within this


@dataclass(frozen=True)
class Strategy:
    """What the walk uses at a caution level, for a commanded gait and step height."""

    level: int
    gait: str
    step_height: float
    speed_scale: float
    reason: str = ""
    stretch: float = 1.0  # cycle period factor: the raised step at the same
    # vertical foot speed (the servos' limit)

    def describe(self) -> str:
        return (
            f"strategy level {self.level}: {self.gait}, step {1000 * self.step_height:.0f} mm,"
            f" period x{self.stretch:.2f}, speed x{self.speed_scale:.2f}"
            + (f" ({self.reason})" if self.reason else "")
        )


class ContactWatch:
    """Early and missed contacts from the foot switches and the swing plan (the reflex
    service's rules, `services/reflex`), fed once a tick."""

    def __init__(
        self,
        early_margin_s: float = 0.06,
        missed_grace_s: float = 0.08,
        early_from: float = 0.15,
        persist_s: float = 0.02,
    ):
        self.early_margin_s = early_margin_s
        self.early_from = early_from
        self.missed_grace_s = missed_grace_s
        self.persist_s = persist_s
        self.pending = np.full(N_LEGS, math.nan)  # t an early closure was first seen
        self.pending_detail = [""] * N_LEGS
        self.swing = np.zeros(N_LEGS, dtype=bool)
        self.contact = np.zeros(N_LEGS, dtype=bool)
        self.stance_since = np.full(N_LEGS, math.nan)
        self.missed_done = np.zeros(N_LEGS, dtype=bool)

    def update(
        self, t: float, swing, progress, touchdown_in, contacts
    ) -> list[tuple[int, str, str]]:
        """(leg, kind, detail) for this reading. t: the time (on the plan's clock) the
        switches were read at; swing (6,), swing progress (6,, 0..1) and touchdown_in
        (6,) s: the plan the robot was executing then; contacts (6,) or None (no
        switches: nothing). An early closure is reported once a later reading (at least
        `persist_s` on) still has the switch closed — landed on it or not."""
        swing = np.asarray(swing, dtype=bool)
        out: list[tuple[int, str, str]] = []
        if contacts is None:
            self.swing = swing.copy()
            return out
        c = np.asarray(contacts, dtype=bool)
        # the per-leg reads as Python values (the same ones, without numpy's scalar overhead)
        was_swing, was_contact = self.swing.tolist(), self.contact.tolist()
        progress, touchdown_in = np.asarray(progress).tolist(), np.asarray(touchdown_in).tolist()
        for i, (sw, ci) in enumerate(zip(swing.tolist(), c.tolist(), strict=True)):
            if sw and not was_swing[i]:
                self.stance_since[i] = math.nan
            if not sw and was_swing[i]:
                self.stance_since[i] = t
                self.missed_done[i] = False
            if (
                sw
                and ci
                and not was_contact[i]
                and progress[i] >= self.early_from
                and touchdown_in[i] > self.early_margin_s
            ):
                self.pending[i] = t
                self.pending_detail[i] = f"contact {touchdown_in[i]:.2f} s before touchdown"
            elif not ci:
                self.pending[i] = math.nan  # a bounce: opened again
            elif not math.isnan(self.pending[i]) and t >= self.pending[i] + self.persist_s - 1e-9:
                self.pending[i] = math.nan
                out.append((i, EARLY, self.pending_detail[i]))
            since = self.stance_since[i]
            if (
                not sw
                and not math.isnan(since)
                and not ci
                and not self.missed_done[i]
                and t - since > self.missed_grace_s
            ):
                self.missed_done[i] = True
                out.append((i, MISSED, f"no ground {t - since:.2f} s after touchdown"))
            if ci and not sw:
                self.stance_since[i] = math.nan  # found its ground
        self.swing, self.contact = swing.copy(), c.copy()
        return out


def base_gait(gait: str) -> str:
    """The gait walked at caution level 0: `auto` starts from tripod."""
    return ORDER[0] if gait == AUTO else gait


class GroundWatch:
    """The body's signals of irregular ground for gait `auto`: rocking and an incline the
    leveling cannot take (module doc), fed once a tick with the inclinometer."""

    def __init__(self):
        self.mean: np.ndarray | None = None  # (roll, pitch), rad: the slow tilt
        self.now: np.ndarray | None = None  # (roll, pitch), rad: the tilt over ROCK_SHORT

    def update(self, dt: float, tilt, slope: float, level_max: float) -> list[tuple[str, str]]:
        """(kind, detail) events. tilt: (roll, pitch) read now (None: no inclinometer);
        slope: the support plane's inclination, rad; level_max: the leveling's limit."""
        out = []
        if slope > level_max:
            out.append(
                (INCLINE, f"ground {math.degrees(slope):.1f} deg > {math.degrees(level_max):.0f}")
            )
        if tilt is None:
            return out
        tilt = np.asarray(tilt, dtype=float)
        if self.mean is None:
            self.mean = tilt.copy()
            self.now = tilt.copy()
        self.mean += min(1.0, dt / ROCK_TAU) * (tilt - self.mean)
        self.now += min(1.0, dt / ROCK_SHORT) * (tilt - self.now)
        rock = math.degrees(float(np.max(np.abs(self.now - self.mean))))
        if rock > AUTO_ROCK_DEG:
            out.append((BODY_MOTION, f"body rocks {rock:.1f} deg"))
        return out


class StrategyPolicy:
    """Caution level from the reflex events; see the module doc. `s`: the GaitSettings
    (its strategy_* fields are read at every call, so online changes apply at once)."""

    def __init__(self, s):
        self.s = s
        self.level = 0
        self.reason = ""
        self.changes = 0
        self.events: deque = deque()  # (t, leg, kind) counted, within the window
        self.clean = 0.0  # gait cycles since the last event or change
        self._last: dict[tuple[int, str], float] = {}
        self.counted = 0

    def observe(self, t: float, leg: int, kind: str) -> bool:
        """An early or missed contact of `leg` at t; False if not counted (strategy off,
        or the same leg and kind within DEDUP_S: one contact seen twice)."""
        if kind not in KINDS:
            raise ValueError(f"unknown reflex event kind {kind!r}; known: {', '.join(KINDS)}")
        if not (0 <= leg < N_LEGS or (leg == BODY and kind in (BODY_MOTION, INCLINE))):
            raise ValueError(f"leg {leg} out of range 0..{N_LEGS - 1}")
        last = self._last.get((leg, kind), -math.inf)
        if not self.active or t - last < DEDUP_S:
            return False
        self._last[(leg, kind)] = t
        self.events.append((t, leg, kind))
        self.clean = 0.0
        self.counted += 1
        return True

    @property
    def active(self) -> bool:
        """Events count: the strategy is on, or the gait is `auto`."""
        return bool(self.s.strategy) or self.s.gait == AUTO

    @property
    def max_level(self) -> int:
        return AUTO_MAX_LEVEL if self.s.gait == AUTO else int(self.s.strategy_max_level)

    def update(self, t: float, dt: float, period: float, stepping: bool) -> str | None:
        """Advance to t (dt since the last call; period: the present gait cycle, s).
        Returns the reason when the level changed, else None."""
        s = self.s
        if not self.active:
            self.events.clear()
            if self.level:
                return self._set(0, "strategy switched off: the commanded gait")
            return None
        while self.events and self.events[0][0] < t - s.strategy_window:
            self.events.popleft()
        if len(self.events) >= s.strategy_events and self.level < self.max_level:
            what = ", ".join(
                f"{'body' if leg == BODY else LEG_NAMES[leg]} {kind}"
                for _, leg, kind in self.events
            )
            label = "contact" if all(k in (EARLY, MISSED) for _, _, k in self.events) else "ground"
            self.events.clear()
            return self._set(
                self.level + 1,
                f"{s.strategy_events} {label} events within {s.strategy_window:g} s: {what}",
            )
        if self.level > self.max_level:
            return self._set(self.max_level, "strategy_max_level lowered")
        if stepping and period > 0:
            self.clean += dt / period
        if self.level and self.clean >= s.strategy_clean_cycles:
            self.events.clear()  # older than the clean cycles: acted on already
            return self._set(self.level - 1, f"{s.strategy_clean_cycles} clean cycles")
        return None

    def _set(self, level: int, why: str) -> str:
        up = level > self.level
        self.level, self.clean = level, 0.0
        self.changes += 1
        self.reason = why if level else ""
        return ("more cautious: " if up else "less cautious: ") + why

    def strategy(self, gait: str, step_height: float) -> Strategy:
        """The walk at the present level for the commanded gait and step height."""
        k = self.level
        g = ORDER[min(ORDER.index(base_gait(gait)) + k, len(ORDER) - 1)]
        h = min(STEP_HEIGHT_MAX, step_height + k * self.s.strategy_step_gain)
        return Strategy(
            k, g, h, float(self.s.strategy_speed_scale) ** k, self.reason, max(1.0, h / step_height)
        )


__all__ = [
    "AUTO",
    "BODY",
    "BODY_MOTION",
    "EARLY",
    "INCLINE",
    "KINDS",
    "MISSED",
    "ORDER",
    "SOURCES",
    "ContactWatch",
    "GroundWatch",
    "Strategy",
    "StrategyPolicy",
    "base_gait",
]
