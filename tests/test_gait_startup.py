"""The gait service's start: kernels in before it is announced; a lockstep run waits for that."""

from __future__ import annotations

import threading
import time

import pytest
from ragno.services.gait.service import GaitService

from ragno.gait import GaitSettings
from ragno.robot import kernels
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions


@pytest.mark.parametrize("lockstep", [True, False])
def test_the_gait_announces_itself_once_its_kernels_are_loaded(monkeypatch, robot_name, lockstep):
    """Loading the kernels holds the GIL for a while: in lockstep the run's sim starts once
    the gait is announced (its liveliness token), so the loading must come before it, not
    inside the run's first ticks."""
    loaded = threading.Event()

    def warm_up(on_ready=None):
        def load():
            time.sleep(0.4)
            loaded.set()
            on_ready({})

        th = threading.Thread(target=load, daemon=True)
        th.start()
        return th

    monkeypatch.setattr(kernels, "ENABLED", True)
    monkeypatch.setattr(kernels, "warm_up", warm_up)
    opts = NodeOptions(robot=robot_name, multicast=False)
    seen = []
    with Node("gait", opts, params=GaitSettings(), install_signals=False) as node:
        svc = GaitService(node, GaitSettings(lockstep=lockstep))
        announce = node.ready

        def ready():
            seen.append(loaded.is_set())
            announce()
            node.stop()

        node.ready = ready
        svc.run()
        assert node._token is not None
    assert seen and seen[0] is True


def test_a_lockstep_run_waits_for_the_gait_to_announce_itself(zsession, robot_name):
    """`ragno run --lockstep` starts the sim once the gait's token answers; without one it
    says which service did not come."""
    from ragno.experiment.runner import _wait_alive
    from ragno.msgs import keys

    with pytest.raises(RuntimeError, match="the gait did not announce itself"):
        _wait_alive(zsession, robot_name, "gait", 0.3)
    token = zsession.liveliness().declare_token(keys.ALIVE.expr(robot_name, "gait"))
    try:
        t0 = time.monotonic()
        _wait_alive(zsession, robot_name, "gait", 10.0)
        assert time.monotonic() - t0 < 5.0
    finally:
        token.undeclare()
