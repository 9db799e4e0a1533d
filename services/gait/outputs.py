"""What a gait tick sends: cmd/joints, then gait/phase and state/odometry in one batch, and its log.

cmd/joints goes first, express, alone at its priority: the robot waits for it. gait/phase
(the registry's `batched` profile) is queued and flushed by the express state/odometry
put right after it at the same priority: one Zenoh batch, received in that order.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Callable

import numpy as np

from ragno.gait import GaitEngine, Odometry, Sensors, Tick
from ragno.msgs import BodyPose, GaitPhase, JointCommand, keys
from ragno.runtime.node import Node

log = logging.getLogger("ragno.gait")
MARGIN_FLOOR = -1.0  # m: a margin of -inf (fewer than 3 feet down) is sent as this
CLAMP_LOG_PERIOD = 5.0  # s: a persisting clamp is logged again this often


def joint_command(out: Tick, tick: int) -> JointCommand:
    """The tick's joint references (hold before the first joint state)."""
    if out.q is None:
        return JointCommand(hold=True, tick=tick)
    return JointCommand(position=out.q.tolist(), mode=out.modes, tick=tick)


def phase_message(out: Tick) -> GaitPhase:
    ph = GaitPhase(
        gait=out.gait.gait_type,
        transitioning=out.transitioning,
        clamp_reason=out.clamp_reason,
        stability_margin=max(MARGIN_FLOOR, out.margin),
        standing_up=out.standing_up,
    )
    add = ph.legs.add
    for swing, phase, event_in in zip(
        out.swing.tolist(), out.phase.tolist(), out.event_in.tolist(), strict=True
    ):
        add(swing=swing, phase=phase, touchdown_in=event_in)
    return ph


class Outputs:
    """The three publishers and the leg odometry; `on_sent(seq, t)` hears of each command."""

    def __init__(self, node: Node, engine: GaitEngine, on_sent: Callable[[int, float], None]):
        self.engine = engine
        self.pub_joints = node.publisher(keys.CMD_JOINTS)  # to the robot: checked here too
        # gait/phase and state/odometry, built here every tick, are checked by their
        # receivers only: the sender's check (~40 us of CPU a tick for the phase's six legs)
        # would guard nothing a receiver does not (tests/test_gait_outputs.py decodes them)
        self.pub_phase = node.publisher(keys.GAIT_PHASE, validate=False)
        self.pub_odom = node.publisher(keys.STATE_ODOM, validate=False)
        self.odom = Odometry()
        self._on_sent = on_sent
        self._last_cmd: JointCommand | None = None
        self._t_odom: float | None = None

    def publish(self, out: Tick, t: float, tick: int, sn: Sensors) -> None:
        self._put_joints(joint_command(out, tick), t)
        ph = phase_message(out)
        odom = self._odometry(out, t, sn)
        self.pub_phase.put(ph, stamp=t)  # queued, then flushed with the odometry
        self.pub_odom.put(odom, stamp=t)

    def resend(self, t: float) -> None:
        """The last joint command again, stamped t (a tick asked for twice)."""
        self._put_joints(self._last_cmd, t)

    def _put_joints(self, cmd: JointCommand, t: float) -> None:
        self.pub_joints.put(cmd, stamp=t)
        self._on_sent(self.pub_joints.seq, t)
        self._last_cmd = cmd

    def _odometry(self, out: Tick, t: float, sn: Sensors) -> BodyPose:
        """The leg odometry moved on to t by the measured stance feet (the switches' where
        there are any) and the gyro's yaw, as a BodyPose."""
        eng = self.engine
        dt = 1.0 / eng.s.rate_hz if self._t_odom is None else t - self._t_odom
        self._t_odom = t
        feet = sn.feet_body() if sn.joints is not None else None
        stance = out.stance if sn.contacts is None else out.stance & sn.contacts
        yaw = eng.heading.yaw if eng.heading.have_gyro else None
        o = self.odom
        o.update(max(dt, 0.0), feet, stance, out.twist, yaw)
        return BodyPose(
            x=o.x,
            y=o.y,
            z=eng.height.h,
            yaw=o.yaw,
            roll=eng.level.tilt[0],
            pitch=eng.level.tilt[1],
            vx=o.vx,
            vy=o.vy,
            wz=o.wz,
            source="odometry",
        )


def clamp_kind(reason: str) -> str:
    """A clamp reason without its legs and figures: a walk limited by one leg then its
    neighbour (lf, lr, lf...) or by a figure that creeps is the same clamp, logged once."""
    return _LEG_OR_FIGURE.sub("#", reason)


_LEG_OR_FIGURE = re.compile(r"\b(?:lf|lm|lr|rf|rm|rr)\b|[-+]?\d+(?:\.\d+)?")


class TickLog:
    """The tick's log lines: engine events, mode changes, and a clamp when its kind
    changes (`clamp_kind`; and every CLAMP_LOG_PERIOD while it lasts)."""

    def __init__(self, engine: GaitEngine):
        self.engine = engine
        self._clamp_logged = ("", -math.inf)  # (reason, t) last logged
        self._last_mode = ""

    def tick(self, out: Tick, t: float) -> None:
        for e in out.events:
            log.info("t=%.2f: %s", t, e)
        if out.mode != self._last_mode:
            log.info("t=%.2f: %s (%s)", t, out.mode, out.gait.name)
            self._last_mode = out.mode
        reason, when = self._clamp_logged
        kind = clamp_kind(out.clamp_reason) if out.clamp_reason else ""
        if out.clamp_reason and (kind != reason or t - when > CLAMP_LOG_PERIOD):
            lim = self.engine.limit
            log.warning(
                "command clamped to %s: %s",
                np.round(lim.twist, 3).tolist() if lim else "-",
                out.clamp_reason,
            )
            self._clamp_logged = (kind, t)
        elif not out.clamp_reason and reason:
            self._clamp_logged = ("", -math.inf)
