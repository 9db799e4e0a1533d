"""Omnidirectional strides: the steady walking cycle of a command, checked and clamped.

`cycle_feet` gives the foot points of one steady cycle of a pattern under a constant
body twist (stance feet centred on their neutral points, swings from liftoff to
touchdown point on the lifted arc). `StrideLimiter.limit` scales a command down
until that cycle is feasible everywhere: the stride no longer than `stride_max`, every
foot point reachable (`ragno.robot.kinematics` IK within the joint limits), neighbouring legs
clear of each other (`ragno.robot.stability.adjacent_leg_clearance`), the joints within the
servo speed, and the centre of mass inside the support polygon by `min_margin`
(`ragno.robot.stability.polygon_margin`). It says which limit bound the command, and why.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ragno.gait.patterns import GaitPattern
from ragno.gait.trajectory import carry, ease, lift
from ragno.robot import kernels, kinematics, stability
from ragno.robot.geometry import LEG_NAMES

COARSE = np.array([1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.05, 0.0])
JOINT_NAMES = ("coxa", "femur", "tibia")
ELBOW = kinematics.elbow_sign("up")  # the IK's elbow, as the kernels take it


@dataclass(frozen=True)
class CycleSpec:
    """What a steady cycle depends on besides the twist."""

    pattern: GaitPattern
    duty: float
    period: float  # s
    step_height: float  # m
    stance_z: float  # foot point z in G (negative: below the body origin)
    stride_max: float  # m, longest allowed stance travel of any foot
    slope: tuple[float, float] = (0.0, 0.0)  # support plane dz = b x + c y (body frame)
    rot_lb: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))  # level <- body


@dataclass(frozen=True)
class StrideLimit:
    """The outcome of clamping one command."""

    scale: float  # 1.0: the command as asked
    twist: tuple[float, float, float]
    reason: str  # empty unless scale < 1
    min_margin: float  # m, over the cycle at the chosen scale
    stride: float  # m, longest foot travel at the chosen scale
    standing_ok: bool = True  # standing still is walkable (False: the posture is not)


def cycle_feet(neutral, twist, spec: CycleSpec, samples: int = 48):
    """Feet (..., K, 6, 3) (body frame) over one steady cycle, and stance (K, 6) bool.

    twist (..., 3) broadcasts (e.g. one row per candidate scale).
    """
    tw = np.asarray(twist, dtype=float)[..., None, None, :]  # (..., 1, 1, 3)
    n, tau, stance, s_ease, zextra, (stance_z, b, c, t_st) = _cycle_inputs(neutral, spec, samples)
    if kernels.ready and np.ndim(twist) == 2:  # compiled: the same operations, the same bits
        feet, aep, pep = kernels.cycle_feet(
            n, tw[:, 0, 0], tau, stance, s_ease, zextra, stance_z, b, c, t_st
        )
        return feet, np.array(stance), aep, pep
    p_st = carry(n, tw, tau)  # (..., K, 6, 3)
    # touchdown and liftoff points do not depend on the sample: one row (..., 1, 6, 3),
    # broadcast below (element by element the same values as a (K, 6) tau of them)
    aep = carry(n, tw, np.full((1, stance.shape[1]), -0.5 * t_st))
    pep = carry(n, tw, np.full((1, stance.shape[1]), 0.5 * t_st))
    p_sw = pep + (aep - pep) * s_ease[..., None]
    feet = np.where(stance[..., None], p_st, p_sw)
    feet[..., 2] = stance_z + b * feet[..., 0] + c * feet[..., 1] + zextra
    return feet, np.array(stance), aep[..., 0, :, :], pep[..., 0, :, :]


def _cycle_inputs(neutral, spec: CycleSpec, samples: int) -> tuple:
    """What a cycle's feet are made of besides the twist: the neutral points on the plane
    (6, 3), each sample's stance time tau, stance, swing ease and lift (K, 6), and
    (stance z, plane b, c, stance time)."""
    n = np.array(neutral, dtype=float)
    n[:, 2] = spec.stance_z
    n[:, 0] -= spec.slope[0] * spec.stance_z  # as GaitEngine.neutral_points
    n[:, 1] -= spec.slope[1] * spec.stance_z
    beta, period = spec.duty, spec.period
    stance, tau, _u, s_ease, zextra = _samples(
        tuple(spec.pattern.offsets), beta, period, spec.step_height, samples
    )
    b, c = spec.slope
    return n, tau, stance, s_ease, zextra, (spec.stance_z, b, c, beta * period)


@functools.lru_cache(maxsize=64)
def _samples(offsets: tuple, beta: float, period: float, step_height: float, samples: int):
    """What a cycle's samples are, whatever the twist (read-only, cached): stance (K, 6),
    the stance time tau (0 in swing), the swing progress u, its ease and the lift."""
    phis = (np.arange(samples) + 0.5) / samples  # mid-sample: no beat boundary
    theta = np.mod(phis[:, None] - np.asarray(offsets)[None, :], 1.0)  # (K, 6)
    stance = theta < beta
    tau = np.where(stance, (theta - 0.5 * beta) * period, 0.0)
    u = np.where(stance, 0.0, (theta - beta) / (1.0 - beta))
    out = (stance, tau, u, ease(u), np.where(stance, 0.0, step_height * lift(u)))
    for a in out:
        a.setflags(write=False)
    return out


# What `_Cycle` depends on besides the twists: every CycleSpec field but the attitude.
_BODY_FIELDS = ("pattern", "duty", "period", "step_height", "stance_z", "stride_max", "slope")
CYCLES_KEPT = 64  # body-frame cycles cached (least recently used dropped; ~0.2 MB each)
MEMOS_KEPT = 32  # the compiled scan's (~0.25 MB each)


class _Cycle:
    """The attitude-free figures of candidate twists (S, 3) over one steady cycle: the
    feet (body frame), strides, and, filled in as `evaluate` gets to them, the IK (where
    `ik_have`), joint speeds, leg clearance and CoM."""

    def __init__(self, feet_b, stance, aep, pep, stride_max: float):
        self.feet_b, self.stance = feet_b, stance
        self.stride = np.linalg.norm((aep - pep)[..., :2], axis=-1)  # (S, 6)
        self.stride_ok = self.stride.max(axis=-1) <= stride_max + 1e-9
        n_c, k_n = feet_b.shape[:2]
        self.q = np.full((n_c, k_n, 18), np.nan)
        self.ok = np.zeros((n_c, k_n, 6), dtype=bool)
        self.ik_have = np.zeros(n_c, dtype=bool)
        self.reach_all = np.zeros(n_c, dtype=bool)  # every foot point reachable
        self.speed_max = np.zeros(n_c)
        self.speed = np.zeros((n_c, 18))
        self.clear = np.full((n_c, k_n, 4), np.inf)
        self.com = np.full((n_c, k_n, 3), np.nan)
        self._checked = np.zeros(n_c, dtype=bool)

    def ik(self, idx: list[int], dt: float) -> None:
        """IK (and, where reachable within the stride, the joint speeds) of the candidates
        idx not done yet, as one batch: each candidate's own (K, 6, 3) matmul and IK, so
        the same bits whichever others come with it."""
        need = [j for j in idx if not self.ik_have[j]]
        if not need:
            return
        self.q[need], self.ok[need] = kinematics.joints_from_feet_body(
            self.feet_b[need], raise_on_error=False
        )
        self.ik_have[need] = True
        self.reach_all[need] = self.ok[need].all(axis=(-1, -2))
        new = [j for j in need if self.stride_ok[j] and self.reach_all[j]]
        if new:  # cheap: every reachable candidate at once
            qs = self.q[new]
            self.speed[new] = (np.abs(np.roll(qs, -1, axis=-2) - qs) / dt).max(axis=-2)
            self.speed_max[new] = self.speed[new].max(axis=-1)

    def check(self, sel: list[int]) -> None:
        """Leg clearance and CoM of the candidates sel (reachable everywhere, so q is
        finite), those not done yet, as one batch."""
        need = [j for j in sel if not self._checked[j]]
        if need:
            qs = self.q[need]  # (n, K, 18)
            self.clear[need], self.com[need] = stability.clearance_and_com(qs)  # (n, K, 4|3)
            self._checked[need] = True


def _figures(feasible, ok, feet_b, stride, stride_ok, clear, speed, margin) -> dict:
    """`StrideLimiter.evaluate`'s answer."""
    return {
        "feasible": feasible,
        "reach_ok": ok,
        "feet_b": feet_b,
        "stride": stride,
        "clear": clear,
        "speed": speed,
        "margin": margin,
        "margin_min": margin.min(axis=-1),
        "stride_ok": stride_ok,
        "clear_min": clear.min(axis=(-1, -2)),
    }


def _round5(x: float) -> float:
    """np.round(x, 5) of a float, as numpy forms it (x * 1e5, to the even integer, / 1e5;
    a zero's sign kept): the limiter's cache key."""
    y = x * 1e5
    if not math.isfinite(y):
        return float(np.round(x, 5))
    return math.copysign(float(round(y)), y) / 1e5


class StrideLimiter:
    """Clamps body twists to what a pattern can walk; caches the last few answers."""

    def __init__(
        self,
        neutral,
        min_margin: float = 0.012,
        min_clearance: float = 0.002,
        joint_speed_max: float = 5.0,
        samples: int = 48,
    ):
        self.neutral = np.asarray(neutral, dtype=float)
        self.min_margin = min_margin
        self.min_clearance = min_clearance
        self.joint_speed_max = joint_speed_max
        self.samples = samples
        self._cache: dict = {}  # (twist, spec, min_margin) -> StrideLimit
        self._cycles: dict[tuple, _Cycle] = {}  # attitude-free part, least recent first
        self._scan_inputs: dict[tuple, tuple] = {}  # the compiled scan's, per posture
        self._memos: dict[tuple, tuple] = {}  # and its attitude-free figures, least recent first
        self._twist_key: tuple = (b"", ())  # the last command's bytes and its cache key
        self._spec_parts: tuple = (None, (), None)  # the last spec, its body fields, rot_lb

    # -- evaluation -------------------------------------------------------------------
    def _cycle(self, tw: np.ndarray, spec: CycleSpec) -> _Cycle:
        """The body-frame part of evaluating candidates tw (S, 3) under spec, cached: it
        does not depend on the attitude (`rot_lb`), which changes far more often than
        the posture (the inclinometer's grid is finer than the support plane's)."""
        key = (tw.tobytes(), tw.shape, *(getattr(spec, f) for f in _BODY_FIELDS))
        cyc = self._cycles.get(key)
        if cyc is None:
            cyc = _Cycle(*cycle_feet(self.neutral, tw, spec, self.samples), spec.stride_max)
            if len(self._cycles) >= CYCLES_KEPT:
                self._cycles.pop(next(iter(self._cycles)))
        else:
            del self._cycles[key]  # re-inserted last: the oldest is the least recently used
        self._cycles[key] = cyc
        return cyc

    def clear_cache(self) -> None:
        """Forget every cached answer (the benchmark's cost of a new command)."""
        self._cache.clear()
        self._cycles.clear()
        self._memos.clear()

    def evaluate(self, twists, spec: CycleSpec, first: bool = False, explain=True) -> dict:
        """Per-candidate figures for twists (S, 3): feasibility and the first reason.

        Stride and reach (IK) come first and are cheap; servo speed, leg clearance and
        the support margin are computed only for candidates that pass both (speed 0,
        clearance inf, margin -inf for the others: they are infeasible anyway). With
        `first`, what `limit` needs: candidates are checked in order and checking stops
        at the first feasible one (later ones are left unchecked, infeasible), past the
        first candidate the reach (IK, `reach_ok`) only where the stride passes, and
        (up to the last) clearance and margin only where the joint speed passes.
        Every figure computed has the same bits either way, and whether or not the
        body-frame part (`_cycle`: feet, IK, speed, clearance, CoM) came from the cache.
        Compiled (`kernels.scan`), `first` checks only what `limit` reads: each candidate
        up to its first failing check, but (with `explain`) the first candidate up to its
        reason and the last one whole.
        """
        tw = np.atleast_2d(np.asarray(twists, dtype=float))
        if kernels.ready:
            return self._evaluate_compiled(tw, spec, first, explain)
        n_c = len(tw)
        cyc = self._cycle(tw, spec)
        feet_b, stance, stride, stride_ok = cyc.feet_b, cyc.stance, cyc.stride, cyc.stride_ok
        ok, clear, speed = cyc.ok, cyc.clear, cyc.speed
        rot_lb = np.asarray(spec.rot_lb)
        k_n = feet_b.shape[-3]
        margin = np.full((n_c, k_n), -np.inf)
        feasible = np.zeros(n_c, dtype=bool)
        feet_l = kinematics.rotate(feet_b, rot_lb)
        # polygon_margin's degeneracy tolerances scale with the largest stance foot
        # coordinate of its whole batch: a pose carrying exactly that is added to each
        # subset, so every candidate gets the bits it gets among all of them
        f_max = float(
            np.max(np.abs(np.where(stance[..., None], feet_l[..., :2], 0.0)), initial=0.0)
        )
        dt = spec.period / self.samples
        done, nxt, chunk = 0, 0, 1  # candidates [0, done) have IK; [0, nxt) decided
        ik_chunk = 1
        while nxt < n_c:
            if nxt >= done:
                # IK: with `first`, the first candidate alone (a command as asked usually
                # is feasible), then 2, 4 ... more, only those within the stride (the
                # first's reach is its reason, the others' is not needed when their
                # stride fails); else all of them
                hi = min(n_c, done + ik_chunk) if first else n_c
                cyc.ik([j for j in range(done, hi) if not first or j == 0 or stride_ok[j]], dt)
                ik_chunk *= 2
                done = hi
            # clearance and margin (the costly checks): with `first`, only where the
            # joint speed passes (but always the first candidate, whose first failing
            # check is the reason, and the last, standing still in `limit`: its margin
            # is reported if none is feasible), 1, 1, 2, 4 ... candidates at a time
            reach, fast = cyc.reach_all, cyc.speed_max
            sel = [
                j
                for j in range(nxt, done)
                if stride_ok[j]
                and reach[j]
                and (not first or j in (0, n_c - 1) or fast[j] <= self.joint_speed_max)
            ]
            if first:
                sel = sel[:chunk]
                chunk *= 2 if nxt else 1
            nxt = sel[-1] + 1 if first and sel else done
            if not sel:
                continue
            cyc.check(sel)
            margin[sel] = self._margin(sel, cyc.com, feet_l, stance, f_max, rot_lb)
            feasible[sel] = (
                (clear[sel].min(axis=(-1, -2)) >= self.min_clearance)
                & (speed[sel].max(axis=-1) <= self.joint_speed_max)
                & (margin[sel].min(axis=-1) >= self.min_margin)
            )
            if first and feasible[sel].any():
                break
        return _figures(feasible, ok, feet_b, stride, stride_ok, clear, speed, margin)

    def _evaluate_compiled(self, tw, spec: CycleSpec, first: bool, explain: bool) -> dict:
        """`evaluate` in one compiled pass (`kernels.scan`)."""
        if spec is not self._spec_parts[0]:  # `limit` evaluates a spec twice, ticks reuse it
            body = tuple(getattr(spec, f) for f in _BODY_FIELDS)
            self._spec_parts = (spec, body, np.array(spec.rot_lb, dtype=float))
        _, key, rot_lb = self._spec_parts
        cyc = self._scan_inputs.get(key)
        if cyc is None:
            n, *rest, zbc = _cycle_inputs(self.neutral, spec, self.samples)
            # writeable copies: the compiled signature (numba types read-only arrays apart)
            cyc = (n, *(np.array(a) for a in rest), np.array(zbc, dtype=float))
            if len(self._scan_inputs) >= CYCLES_KEPT:
                self._scan_inputs.clear()
            self._scan_inputs[key] = cyc
        return _figures(
            *kernels.scan(
                cyc,
                tw,
                float(spec.stride_max),
                rot_lb,
                spec.period / self.samples,
                (self.min_clearance, self.joint_speed_max, self.min_margin),
                first,
                explain,
                ELBOW,
                kinematics.ik_consts(),
                stability.leg_consts(),
                self._memo(tw, key, cyc[1].shape[0]),
            )
        )

    def _memo(self, tw: np.ndarray, body: tuple, samples: int) -> tuple:
        """The compiled scan's attitude-free figures of candidates tw under the body-frame
        cycle `body` (`kernels.scan_memo`), least recently used dropped: the attitude
        changes far more often than the posture."""
        key = (tw.tobytes(), tw.shape, *body)
        memo = self._memos.pop(key, None)  # re-inserted last
        if memo is None:
            old = None
            if len(self._memos) >= MEMOS_KEPT:
                old = self._memos.pop(next(iter(self._memos)))
            memo = kernels.scan_memo(len(tw), samples, reuse=old)
        self._memos[key] = memo
        return memo

    @staticmethod
    def _margin(sel, com, feet_l, stance, f_max, rot_lb) -> np.ndarray:
        """(n, K) support margin of the candidates sel (reachable everywhere, their CoM
        in `com`), in the level frame."""
        com_l = kinematics.rotate(com[sel], rot_lb)  # (n, K, 3)
        n, k_n = com_l.shape[:2]
        # one flat batch plus a pose with a foot at the largest stance coordinate (all
        # six feet on one point: no polygon, its own margin -inf, ignored)
        pts = np.concatenate([com_l.reshape(-1, 3), np.zeros((1, 3))])
        extra = np.zeros((1, 6, 3))
        extra[..., 0] = f_max
        feet = np.concatenate([feet_l[sel].reshape(-1, 6, 3), extra])
        down = np.concatenate(
            [np.broadcast_to(stance, (n, k_n, 6)).reshape(-1, 6), np.ones((1, 6), dtype=bool)]
        )
        return stability.polygon_margin(pts, feet, down)[:-1].reshape(n, k_n)

    def _reason(self, ev: dict, k: int, spec: CycleSpec) -> str:
        ok = ev["reach_ok"][k]
        if not ok.all():
            kk, leg = (int(v) for v in np.argwhere(~ok)[0])
            p = ev["feet_b"][k, kk, leg]
            code = int(kinematics.ik_reasons(ev["feet_b"][k, kk])[leg])
            why = kinematics.UnreachableError.REASONS[code - 1] if code else "out_of_reach"
            why = why.replace("_", " ")
            return (
                f"reach: leg {LEG_NAMES[leg]} cannot reach ({p[0]:.3f}, {p[1]:.3f}, "
                f"{p[2]:.3f}) m ({why})"
            )
        if not ev["stride_ok"][k]:
            leg = int(np.argmax(ev["stride"][k]))
            return (
                f"stride: leg {LEG_NAMES[leg]} would travel {ev['stride'][k, leg]:.3f} m "
                f"> stride {spec.stride_max:.3f} m"
            )
        if ev["clear_min"][k] < self.min_clearance:
            pair = int(np.argmin(ev["clear"][k].min(axis=0)))
            return (
                f"collision: legs {stability.ADJACENT_PAIR_NAMES[pair]} "
                f"{1000 * ev['clear_min'][k]:.1f} mm apart "
                f"(< {1000 * self.min_clearance:.1f} mm)"
            )
        if ev["speed"][k].max() > self.joint_speed_max:
            j = int(np.argmax(ev["speed"][k]))
            return (
                f"servo speed: leg {LEG_NAMES[j // 3]} {JOINT_NAMES[j % 3]} "
                f"{ev['speed'][k, j]:.1f} rad/s > {self.joint_speed_max:.1f} rad/s"
            )
        return (
            f"stability: margin {1000 * ev['margin_min'][k]:.1f} mm "
            f"< {1000 * self.min_margin:.1f} mm"
        )

    # -- clamping ---------------------------------------------------------------------
    def limit(self, twist, spec: CycleSpec) -> StrideLimit:
        """The largest scale s <= 1 with s * twist walkable, and why it is not 1."""
        tw = np.asarray(twist, dtype=float)
        raw = tw.tobytes()
        if raw != self._twist_key[0]:  # the command rounded once while it stays
            self._twist_key = (raw, tuple(_round5(v) for v in tw.tolist()))
        key = (self._twist_key[1], spec, self.min_margin)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        ev = self.evaluate(COARSE[:, None] * tw, spec, first=True)
        feas = ev["feasible"]
        if feas[0]:
            res = StrideLimit(
                1.0,
                tuple(float(v) for v in tw),
                "",
                float(ev["margin_min"][0]),
                float(ev["stride"][0].max()),
            )
        else:
            reason = self._reason(ev, 0, spec)
            good = np.flatnonzero(feas)
            if len(good) == 0:
                res = StrideLimit(
                    0.0,
                    (0.0, 0.0, 0.0),
                    reason + " (even standing still)",
                    float(ev["margin_min"][-1]),
                    0.0,
                    standing_ok=False,
                )
            else:
                lo = COARSE[good[0]]
                hi = COARSE[good[0] - 1]
                fine = np.linspace(hi, lo, 7)[1:-1]
                ev2 = self.evaluate(fine[:, None] * tw, spec, first=True, explain=False)
                best, m, st = lo, ev["margin_min"][good[0]], ev["stride"][good[0]].max()
                for i, s in enumerate(fine):
                    if ev2["feasible"][i]:
                        best, m, st = s, ev2["margin_min"][i], ev2["stride"][i].max()
                        break
                res = StrideLimit(
                    float(best), tuple(float(v) for v in best * tw), reason, float(m), float(st)
                )
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[key] = res
        return res
