"""The compiled substep loop (ragno/twin/substeps.py) gives SimEngine the Python loop's bits."""

from __future__ import annotations

import numpy as np
import pytest
from scripted import tripod_command, tripod_feet

from ragno.msgs import JointCommand, LegMode
from ragno.robot import kernels, kinematics
from ragno.scenario import parse_scenario
from ragno.twin import substeps
from ragno.twin.engine import SimEngine
from ragno.twin.servos import HS645MG, ServoBank

SWING, STANCE, RELEASE = LegMode.LEG_MODE_SWING, LegMode.LEG_MODE_STANCE, LegMode.LEG_MODE_RELEASE


@pytest.fixture(autouse=True)
def _loaded():
    assert kernels.AVAILABLE, "numba missing: pip install -r requirements-dev.txt (or .[fast])"
    assert substeps.load() is not None, "the substep loop could not be built"
    assert substeps.ready


def _scenario(terrain: str):
    return parse_scenario(f"name: t\nduration: 60\nseed: 3\nterrain: {terrain}\n")


def _figures(e: SimEngine) -> np.ndarray:
    """Everything a tick publishes and keeps, as one vector."""
    return np.concatenate(
        [
            e._vector(),
            e.d.qpos,
            e.d.qvel,
            e.d.ctrl,
            e.servos.commanded,
            e.servos.latched,
            [e._since_refresh, e.instabilities],
        ]
    )


def _walk(terrain: str, compiled: bool, monkeypatch) -> list[np.ndarray]:
    """A tripod walk with swing modes (the switch watch blocks feet that land), a hold,
    a relax, limp servos and a silence that trips the watchdog: every tick's figures."""
    monkeypatch.setattr(substeps, "ready", compiled)
    e = SimEngine(_scenario(terrain))
    out = []
    for k in range(260):
        t = k * e.period
        if k < 150:
            cmd = tripod_command(t, vx=0.08)
            _, swing = tripod_feet(t - 0.1, vx=0.08)  # swing on past the landing
            if k % 40 > 20:  # some ticks ask for the block: a foot that lands stops
                cmd.mode[:] = [SWING if s else STANCE for s in swing]
            elif k % 40 == 0:
                cmd.mode[:] = [RELEASE] * 6
            e.apply(cmd)
        elif k == 160:
            e.apply(JointCommand(hold=True))
        elif k == 175:
            e.apply(JointCommand(relax=True))
        elif k == 190:
            q = kinematics.standing_joints()
            on = np.ones(18, dtype=bool)
            on[[1, 7, 13]] = False
            e.set_servo_targets(q, on)
        # 200 on: no commands (the watchdog)
        e.step()
        out.append(_figures(e))
    return out


@pytest.mark.parametrize("terrain", ["{kind: flat}", "{kind: rough, amplitude: 0.02}"])
def test_a_walk_steps_the_same_bits_compiled_and_in_python(terrain, monkeypatch):
    python = _walk(terrain, False, monkeypatch)
    compiled = _walk(terrain, True, monkeypatch)
    for k, (a, b) in enumerate(zip(python, compiled, strict=True)):
        assert np.array_equal(a.view(np.int64), b.view(np.int64)), f"tick {k + 1} differs"
    blocked = sum(bool(f[54:60].any()) for f in python)
    assert blocked > 0, "no foot was blocked: the switch watch went untested"


def test_the_drive_law_is_np_interp_to_the_bit():
    bank = ServoBank(HS645MG)
    xp, fp = bank.drive_law
    rng = np.random.default_rng(1)
    e = np.concatenate(
        [
            rng.normal(0.0, 0.05, 4000),
            rng.uniform(-1.0, 1.0, 1000),
            xp,
            np.nextafter(xp, np.inf),
            np.nextafter(xp, -np.inf),
            [0.0, -0.0, np.inf, -np.inf, np.nan],
        ]
    )
    want = np.interp(e, xp, fp)
    got = np.empty_like(e)
    for i in range(0, len(e), 18):
        chunk = e[i : i + 18]
        q = -chunk  # the loop forms latched - q: 0 - (-e) = e
        ctrl = np.empty(len(chunk))
        _run_drive(np.zeros(len(chunk)), q, ctrl, xp, fp)
        got[i : i + 18] = ctrl
    # a NaN error stays NaN (its sign is the test's negation's, not the law's)
    same = want.view(np.int64) == got.view(np.int64)
    assert (same | (np.isnan(want) & np.isnan(got))).all()


def _run_drive(latched, q, ctrl, xp, fp) -> None:
    """The compiled loop's drive law alone (n = 0 steps of physics does no drive, so one
    step on a throw-away model whose ctrl is not ours)."""
    import mujoco

    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    d = mujoco.MjData(m)
    n = len(q)
    none = np.zeros(n, dtype=bool)
    s = np.zeros(1)
    substeps.run(
        m._address,
        d._address,
        1,
        1,
        0,
        latched,
        latched.copy(),
        True,
        none,
        False,
        q,
        ctrl,
        xp,
        fp,
        substeps.interp_slopes(xp, fp),
        np.zeros(n),
        s,
        s,
        s,
        s,
        False,
    )


@pytest.mark.parametrize("compiled", [False, True])
def test_a_diverging_tick_is_counted_and_keeps_sim_time(compiled, monkeypatch):
    monkeypatch.setattr(substeps, "ready", compiled)
    e = SimEngine(_scenario("{kind: flat}"))
    e.d.qvel[:] = 1e200  # MuJoCo resets the state (and its clock) at the first step
    e.step()
    assert e.instabilities == 1 and e.time == pytest.approx(e.period)
    e.step()
    assert e.instabilities == 1 and e.time == pytest.approx(2 * e.period)
