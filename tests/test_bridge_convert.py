"""Frames <-> units (ragno.link.convert): angles, pulses, pots, accelerometer, gyro, calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest
import virtual_robot as vr

from ragno.link import convert
from ragno.link import protocol as sp
from ragno.link.convert import Calibration, ConversionError
from ragno.msgs import JointCommand, LegMode
from ragno.robot import kinematics


def test_default_pots_span_the_servo_range_like_the_sim():
    cal = Calibration()
    lo, hi = kinematics.JOINT_LIMITS_18[:, 0], kinematics.JOINT_LIMITS_18[:, 1]
    assert np.allclose(convert.pots_to_angles([0] * 18, cal), lo)
    assert np.allclose(convert.pots_to_angles([sp.ADC_MAX] * 18, cal), hi)
    lsb = (hi - lo) / sp.ADC_MAX
    assert np.allclose(lsb, math.radians(135) / 1023)


def test_pots_round_trip_with_offsets_and_a_reversed_pot():
    cal = Calibration(
        offsets_us=np.linspace(-40, 40, 18),
        pot_center=np.full(18, 500.0),
        pot_us_per_count=np.where(np.arange(18) % 2, -1.2, 1.1),
    )
    rng = np.random.default_rng(1)
    lim = kinematics.JOINT_LIMITS_18
    q = rng.uniform(lim[:, 0] + 0.2, lim[:, 1] - 0.2)
    counts = np.rint(convert.angles_to_pots(q, cal))
    back = convert.pots_to_angles(counts, cal)
    assert np.all(np.abs(back - q) <= 0.5 * 1.2 * kinematics.RAD_PER_US + 1e-12)


def test_command_to_refs_clamps_to_the_configured_limits():
    q = kinematics.standing_joints().reshape(18)
    pulses, modes = convert.command_to_refs(JointCommand(position=q.tolist()), Calibration())
    assert pulses == [int(v) for v in np.rint(kinematics.angles_to_pulses_us(q))]
    assert modes == [sp.ReflexMode.STANCE] * 6
    cal = Calibration(offsets_us=np.full(18, 50.0), max_us=np.full(18, 1800.0))
    lim = kinematics.JOINT_LIMITS_18
    cmd = JointCommand(position=lim[:, 1].tolist(), mode=[LegMode.LEG_MODE_SWING] * 6)
    pulses, modes = convert.command_to_refs(cmd, cal)
    assert pulses == [1750] * 18  # 1750 + 50 offset = the 1800 us limit
    assert modes == [sp.ReflexMode.SWING] * 6
    pulses, _ = convert.command_to_refs(JointCommand(position=lim[:, 0].tolist()), cal)
    assert pulses == [900] * 18  # never below the servo's own range


@pytest.mark.parametrize(
    "cmd, why",
    [
        (JointCommand(position=[math.nan] * 18), "non-finite"),
        (JointCommand(position=[0.0] * 17), "17 values"),
        (JointCommand(position=[0.0] * 18, mode=[1, 2]), "mode has 2"),
        (JointCommand(position=[0.0] * 18, mode=[9] * 6), "not a LegMode"),
    ],
)
def test_command_to_refs_refuses(cmd, why):
    with pytest.raises(ConversionError, match=why):
        convert.command_to_refs(cmd, Calibration())


def test_inclination_and_gyro_match_the_fixture_model():
    cal = Calibration()
    for roll, pitch in ((0.0, 0.0), (0.2, -0.1), (-0.3, 0.25)):
        ax = -vr.G * math.sin(pitch)
        ay = vr.G * math.sin(roll) * math.cos(pitch)
        rx = vr.MID + ax / vr.G * vr.ACCEL_COUNTS_PER_G
        ry = vr.MID + ay / vr.G * vr.ACCEL_COUNTS_PER_G
        sx, sy = convert.accel_to_si(rx, ry, cal)
        assert (sx, sy) == pytest.approx((ax, ay), abs=1e-9)
        assert convert.inclination(sx, sy) == pytest.approx((roll, pitch), abs=1e-9)
    assert convert.inclination(-20.0, 0.0)[1] == pytest.approx(math.pi / 2)  # clipped
    w = convert.gyro_to_si(vr.MID + 0.5 * vr.GYRO_COUNTS_PER_RAD_S, cal)
    assert w == pytest.approx(0.5)
    bias = convert.GyroBias(4)
    for r in (0.1, 0.3, 0.2, 0.2, 5.0):
        bias.update(r)
    assert bias.done and bias.bias == pytest.approx(0.2)


def test_calibration_file(tmp_path):
    f = tmp_path / "cal.yaml"
    f.write_text(
        "offsets_us: [5, -5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 12]\n"
        "min_us: 950\nmax_us: 2050\ngyro_zero: 500\naccel_counts_per_g: [190, 210]\n"
    )
    cal = Calibration.load(f)
    assert cal.offsets_us[17] == 12 and np.all(cal.min_us == 950) and cal.gyro_zero == 500
    frame = cal.config_frame(300, seq=4)
    assert frame.offsets_us[:2] == (5, -5) and frame.watchdog_ms == 300
    assert sp.decode(sp.encode(frame)) == frame
    for text, why in (
        ("offsets_us: [1, 2]\n", "1 or 18 values"),
        ("min_us: 2000\nmax_us: 1000\n", "min_us > max_us"),
        ("offsets_us: 900\n", "-400..400"),
        ("pot_us_per_count: 0\n", "zero"),
        ("colour: blue\n", "unknown keys colour"),
        ("[1, 2\n", "not valid YAML"),
    ):
        f.write_text(text)
        with pytest.raises(ConversionError, match=why):
            Calibration.load(f)
    with pytest.raises(ConversionError, match="does not exist"):
        Calibration.load(tmp_path / "missing.yaml")
