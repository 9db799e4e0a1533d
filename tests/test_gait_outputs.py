"""What a gait tick sends: its gait/phase and state/odometry decode as their receivers check."""

from __future__ import annotations

import numpy as np
import pytest
from kinsim import KinematicWalk
from ragno.services.gait.outputs import Outputs, phase_message

from ragno.gait import GaitSettings, Sensors
from ragno.msgs import GaitPhase, LegPhase, keys
from ragno.robot import kinematics
from ragno.runtime import codec
from ragno.runtime.endpoints import Publisher


class _Session:
    """The Zenoh side of a Node: each put's bytes kept by key."""

    def __init__(self):
        self.sent: dict[str, list[bytes]] = {}

    def declare_publisher(self, key, **_):
        session = self

        class Pub:
            def put(self, payload):
                session.sent.setdefault(key, []).append(payload)

        return Pub()


class _Node:
    robot, service, _token = "t", "gait", "announced"

    def __init__(self):
        self.session = _Session()

    def publisher(self, spec, service=None, validate=True):
        return Publisher(self, spec, spec.expr(self.robot), validate)

    def now(self) -> float:
        return 0.0


def _old_phase(out) -> GaitPhase:
    """gait/phase as the service built it before (one LegPhase appended per leg)."""
    ph = GaitPhase(
        gait=out.gait.gait_type,
        transitioning=out.transitioning,
        clamp_reason=out.clamp_reason,
        stability_margin=max(-1.0, out.margin),
        standing_up=out.standing_up,
    )
    for i in range(6):
        ph.legs.append(
            LegPhase(
                swing=bool(out.swing[i]),
                phase=float(out.phase[i]),
                touchdown_in=float(out.event_in[i]),
            )
        )
    return ph


@pytest.mark.parametrize("gait", ["tripod", "wave"])
def test_the_phase_and_odometry_sent_decode_as_receivers_check_them(gait):
    """Sent without the sender's check, they are what the receivers' check passes, tick
    by tick over a walk that starts, turns and stops; the phase byte for byte as before."""
    node = _Node()
    w = KinematicWalk(GaitSettings(gait=gait))
    out = Outputs(node, w.eng, on_sent=lambda seq, t: None)
    timeline = {0: (0.1, 0.0, 0.0), 60: (0.05, 0.0, 0.3), 120: (0.0, 0.0, 0.0)}
    for k in range(160):
        if k in timeline:
            w.eng.set_velocity(*timeline[k])
        tick = w.step()
        sn = Sensors(joints=kinematics.joints_from_feet_body(tick.feet))
        out.publish(tick, 0.02 * k, k + 1, sn)
        assert phase_message(tick).SerializeToString() == _old_phase(tick).SerializeToString()
    sent = node.session.sent
    phases = [codec.decode(keys.GAIT_PHASE, b) for b in sent[keys.GAIT_PHASE.expr("t")]]
    poses = [codec.decode(keys.STATE_ODOM, b) for b in sent[keys.STATE_ODOM.expr("t")]]
    assert len(phases) == len(poses) == 160
    assert [p.header.seq for p in phases] == list(range(1, 161))
    assert any(leg.swing for p in phases for leg in p.legs)
    assert poses[-1].x > 0.05 and np.isfinite([p.yaw for p in poses]).all()
