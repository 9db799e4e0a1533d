"""Bring-up: make flash, ragno doctor, ragno calibrate; the hil's injected faults found, fixed."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from ragno.services.hil import harness as hh
from ragno.services.hil.faults import Faults

from ragno import REPO
from ragno.bringup.hilrun import HilRobot
from ragno.config import ConfigError
from ragno.link import convert
from ragno.robot import kinematics

RAGNO = str(Path(sys.executable).with_name("ragno"))
needs_hil = pytest.mark.skipif(bool(hh.tools_missing()), reason=hh.SKIP_REASON)
# The horn offsets calibrate must recover (seeded, +-100 us as the issue asks).
HORN_US = np.round(np.random.default_rng(17).uniform(-100.0, 100.0, 18))
RECOVER_US = 5.0
DOCTOR_HORN_US = 100.0  # the horn offset the doctor test injects
HORN_READ_TOL_US = 8  # what doctor reads of it: the servo deadband and the femur's sag
# doctor on a hil pty: the simulated link's pace (docs/hardware.md), not a real one's
HIL_LINK = ("--timeout-ms", "2000", "--min-rate-hz", "5", "--max-rtt-ms", "500")


def ragno(*args: str, timeout: float = 600, stdin: str | None = None):
    return subprocess.run(
        [RAGNO, *args], capture_output=True, text=True, timeout=timeout, input=stdin
    )


def csv(values) -> str:
    return ",".join(f"{v:g}" for v in values)


# ---------------------------------------------------------------- faults (one function each)
def test_faults_move_the_joint_where_the_mounting_puts_it():
    horn = np.zeros(18)
    horn[4] = 100.0
    f = Faults.from_settings(list(horn), [7], [0, 3], [5])
    w = np.full(18, 1600.0)
    w[2] = 0.0  # no pulse
    j = f.joint_pulses(w)
    assert j[4] == pytest.approx(1500.0)  # joint = w - h
    assert j[7] == pytest.approx(1400.0)  # reversed about neutral
    assert j[2] == 0.0 and j[0] == pytest.approx(1600.0)
    assert f.swap_cs == (0, 3) and f.dead_legs == (5,) and f.any
    assert not Faults.none().any


@pytest.mark.parametrize(
    "args, word",
    [
        (([1.0] * 5, [], [], []), "horn_offsets_us"),
        (([500.0] * 18, [], [], []), "horn_offsets_us"),
        (([], [18], [], []), "reversed_servos"),
        (([], [], [2, 2], []), "swap_cs"),
        (([], [], [], [6]), "dead_legs"),
    ],
)
def test_bad_faults_are_refused_by_name(args, word):
    with pytest.raises(ConfigError, match=word):
        Faults.from_settings(*args)


def test_tools_missing_names_simavr_when_neither_pkg_config_nor_the_folders_have_it(
    monkeypatch,
):
    monkeypatch.setattr(hh, "_pkg_config", lambda *a: None)
    monkeypatch.setattr(hh, "SIMAVR_LIB_GLOBS", ("/nonexistent/*/libsimavr.a",))
    monkeypatch.setattr(hh, "SIMAVR_HEADER_DIRS", ("/nonexistent",))
    missing = hh.tools_missing()
    assert any("libsimavr.a" in m for m in missing) and any("sim_avr.h" in m for m in missing)


@needs_hil
def test_tools_missing_finds_this_machines_simavr_without_a_hard_coded_path():
    assert hh.tools_missing() == []


# ---------------------------------------------------------------- make flash
def make_flash(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["make", "-s", "-C", str(REPO / "firmware"), *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_flash_dry_run_prints_every_avrdude_command_with_fuses_and_verification():
    r = make_flash("flash", "DRY_RUN=1", "PROGRAMMER=avrisp2", "PORT=/dev/ttyACM7")
    assert r.returncode == 0, r.stderr
    cmds = [ln for ln in r.stdout.splitlines() if ln.startswith("avrdude ")]
    assert len(cmds) == 2 * 7, r.stdout  # fuses, then flash: master and six legs
    assert all("-c avrisp2 -P /dev/ttyACM7" in c for c in cmds)
    master_fuses, master_flash = cmds[0], cmds[1]
    assert "-p m128" in master_fuses and "-B 10" in master_fuses
    for fuse in ("lfuse:w:0x3F:m", "lfuse:v:0x3F:m", "hfuse:w:0xC1:m", "efuse:v:0xFF:m"):
        assert fuse in master_fuses
    assert "-e -U flash:w:build/master.hex:i -U flash:v:build/master.hex:i" in master_flash
    legs = [c for c in cmds[2:] if "flash:w:build/leg.hex:i" in c]
    assert len(legs) == 6 and all("-p m8" in c and "flash:v:build/leg.hex:i" in c for c in legs)
    assert sum("hfuse:v:0xD9:m" in c for c in cmds) == 6
    for leg in ("lf", "lm", "lr", "rf", "rm", "rr"):
        assert f"== leg {leg} (ATmega8)" in r.stdout


def test_flash_leg_refuses_an_unknown_leg():
    r = make_flash("flash-leg", "DRY_RUN=1", "LEG=xx")
    assert r.returncode != 0 and "LEG=xx: one of lf lm lr rf rm rr" in r.stdout


@pytest.mark.skipif(shutil.which("avrdude") is None, reason="avrdude not installed (make test)")
def test_avrdude_knows_the_parts_and_the_default_programmer():
    """The names the Makefile passes are this avrdude's (a typo would fail only on the bench)."""
    parts = subprocess.run(["avrdude", "-p", "?"], capture_output=True, text=True).stderr
    progs = subprocess.run(["avrdude", "-c", "?"], capture_output=True, text=True).stderr
    assert any(ln.split()[:1] == ["m128"] for ln in parts.splitlines()), parts[:500]
    assert any(ln.split()[:1] == ["m8"] for ln in parts.splitlines())
    assert any(ln.split()[:1] == ["usbasp"] for ln in progs.splitlines())


def hex_image(path: Path) -> dict[int, int]:
    """Intel HEX data records -> {address: byte} (the images are < 64 KiB: no segments)."""
    out = {}
    for line in path.read_text().split():
        n, addr, kind = int(line[1:3], 16), int(line[3:7], 16), int(line[7:9], 16)
        if kind == 0:
            for i in range(n):
                out[addr + i] = int(line[9 + 2 * i : 11 + 2 * i], 16)
    return out


@pytest.mark.skipif(shutil.which("avrdude") is None, reason="avrdude not installed (make test)")
@pytest.mark.parametrize(
    "target, part, image, fuses",
    [
        ("flash-master", "m128", "master.hex", {"lfuse": 0x3F, "hfuse": 0xC1, "efuse": 0xFF}),
        ("flash-leg", "m8", "leg.hex", {"lfuse": 0x3F, "hfuse": 0xD9}),
    ],
)
def test_make_flash_runs_real_avrdude_and_the_chip_holds_the_image(target, part, image, fuses):
    """avrdude (as `make flash` calls it) against an STK500v1 programmer on a pty with a
    chip behind it: fuses written and verified, chip erased, flash written and verified."""
    from stk500_chip import Stk500Chip

    chip = Stk500Chip(part)
    with chip as port:
        chip_args = ["PROGRAMMER=stk500v1", f"PORT={port}", "AVRDUDE_FLAGS=-b115200"]
        r = subprocess.run(
            ["make", "-s", "-C", str(REPO / "firmware"), target, "LEG=rm", *chip_args],
            capture_output=True,
            text=True,
            timeout=180,
        )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert chip_of(r.stderr) == part
    want = hex_image(REPO / "firmware" / "build" / image)
    assert want and all(chip.flash[a] == b for a, b in want.items())
    assert {k: chip.fuses[k] for k in fuses} == fuses
    assert chip.erased == 1
    assert r.stderr.count("bytes of flash verified") >= 1 and "failed" not in r.stderr


def chip_of(avrdude_log: str) -> str:
    for line in avrdude_log.splitlines():
        if "device signature" in line and "probably" in line:
            return line.split("probably ")[1].rstrip(")")
    return ""


# ---------------------------------------------------------------- doctor / calibrate CLI
def test_doctor_on_a_missing_device_fails_saying_what_to_do(tmp_path):
    r = ragno("doctor", "--device", str(tmp_path / "nothing"), timeout=60)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "FAIL  serial device opens" in r.stdout and "not found" in r.stdout
    assert "rfcomm bind" in r.stdout


def test_calibrate_without_confirmation_moves_nothing(tmp_path):
    r = ragno("calibrate", "--device", str(tmp_path / "nothing"), stdin="n\n", timeout=60)
    assert r.returncode == 1 and "not confirmed" in r.stderr
    assert "body must be supported" in r.stdout


def test_a_bad_calibration_file_is_named(tmp_path):
    bad = tmp_path / "cal.yaml"
    bad.write_text("offsets_us: [1, 2]\n")
    r = ragno("doctor", "--device", "/dev/null", "--calibration", str(bad), timeout=60)
    assert r.returncode != 0 and "offsets_us" in r.stderr


# ---------------------------------------------------------------- on the simulated hardware
@needs_hil
@pytest.mark.slow
def test_doctor_names_a_dead_leg_a_reversed_servo_and_a_horn_offset():
    horn = np.zeros(18)
    horn[10] = DOCTOR_HORN_US  # rf femur
    hil = f"--horn-offsets-us {csv(horn)} --reversed-servos 7 --dead-legs 5"
    hh.build()
    with HilRobot(hil) as tty:
        r = ragno("doctor", "--device", tty, *HIL_LINK)
    out = r.stdout
    assert r.returncode == 1, out + r.stderr
    assert "FAIL  leg rr answers on SPI (chip select PC5)" in out, out
    assert "FAIL  leg lr femur (servo 7) follows a move: REVERSED" in out, out
    # The injected +100 us horn reads back as about -100 us (the femur sags a few us).
    off = re.search(r"FAIL  leg rf femur \(servo 10\) at its reference: ([+-]\d+) us", out)
    assert off and abs(int(off.group(1)) + DOCTOR_HORN_US) <= HORN_READ_TOL_US, out
    assert "SKIP  chip selects move their own legs: not checked: a dead leg" in out, out
    assert "PASS  leg lm answers on SPI" in out and "PASS  master answers" in out
    assert "PASS  leg rf coxa (servo 9) follows a move" in out


@needs_hil
@pytest.mark.slow
def test_doctor_names_swapped_chip_selects():
    hh.build()
    with HilRobot("--swap-cs 0,4") as tty:
        r = ragno("doctor", "--device", tty, *HIL_LINK)
    out = r.stdout
    assert r.returncode == 1, out + r.stderr
    assert "FAIL  chip select PC0 moves leg lf: it moves leg rm" in out, out
    assert "FAIL  chip select PC4 moves leg rm: it moves leg lf" in out, out
    assert "PASS  chip select PC3 moves leg rf" in out, out
    assert "swap the chip-select wires PC0 and PC4 (legs lf and rm)" in out, out
    assert out.count("FAIL") == 2, out


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """ragno calibrate on a hil robot with HORN_US injected; then doctor with its file."""
    hh.build()
    out = tmp_path_factory.mktemp("cal") / "calibration.yaml"
    with HilRobot(f"--horn-offsets-us {csv(HORN_US)}") as tty:
        cal = ragno("calibrate", "--device", tty, "--yes", "--output", str(out), *HIL_LINK[:2])
        doc = ragno("doctor", "--device", tty, "--calibration", str(out), *HIL_LINK)
    return out, cal, doc


@needs_hil
@pytest.mark.slow
def test_calibrate_recovers_injected_offsets_within_5_us(calibrated):
    path, cal, _ = calibrated
    assert cal.returncode == 0, cal.stdout + cal.stderr
    got = np.asarray(yaml.safe_load(path.read_text())["offsets_us"])
    print(f"calibrate: offsets within {np.max(np.abs(got - HORN_US)):.1f} us of the injected")
    assert np.max(np.abs(got - HORN_US)) <= RECOVER_US, (got - HORN_US, cal.stdout)
    assert "before" in cal.stdout and "after" in cal.stdout
    # The bridge reads the file, and reads the joints as the pots see them.
    c = convert.Calibration.load(path)
    q = np.linspace(-0.3, 0.3, 18) + np.tile(kinematics.NEUTRAL_ANGLE, 6)
    joint_pots = convert.angles_to_pots(q, convert.Calibration())
    assert np.allclose(convert.pots_to_angles(joint_pots, c), q, atol=1e-7)


@needs_hil
@pytest.mark.slow
def test_doctor_passes_once_calibrated(calibrated):
    _, _, doc = calibrated
    assert doc.returncode == 0, doc.stdout + doc.stderr
    assert "FAIL" not in doc.stdout


@needs_hil
@pytest.mark.slow
def test_a_calibrated_walk_with_offsets_goes_as_far_and_straight_as_a_true_one(
    calibrated, hil_walk, tmp_path, monkeypatch
):
    from hil_walk import run_walk

    path, cal, _ = calibrated
    assert cal.returncode == 0, cal.stdout + cal.stderr
    monkeypatch.setenv("RAGNO_HIL_HORN_OFFSETS_US", csv(HORN_US))
    monkeypatch.setenv("RAGNO_HIL_BRIDGE_CALIBRATION", str(path))
    results = {"true": hil_walk, "calibrated": run_walk(tmp_path, "hil", "calibrated")}
    ref, got = results["true"], results["calibrated"]
    assert not ref["fell"] and not got["fell"], (ref, got)
    d_ref, d_got = ref["displacement_m"], got["displacement_m"]
    print(f"walk: true {d_ref:.3f} m y {ref['final_pose']['y']:+.3f}; calibrated with offsets")
    print(f"      {d_got:.3f} m y {got['final_pose']['y']:+.3f}")
    assert d_ref > 0.2, ref
    assert abs(d_got - d_ref) <= 0.1 * d_ref, (d_ref, d_got)
    y_ref, y_got = ref["final_pose"]["y"], got["final_pose"]["y"]
    assert abs(y_got - y_ref) <= 0.1 * d_ref, (y_ref, y_got)


def test_the_documented_fuses_are_the_ones_make_flash_writes():
    text = (REPO / "firmware" / "Makefile").read_text()
    doc = (REPO / "docs" / "hardware.md").read_text()
    for var, row in (("MASTER_FUSES", "| master ATmega128 |"), ("LEG_FUSES", "| leg ATmega8 |")):
        line = next(ln for ln in text.splitlines() if ln.startswith(f"{var} :="))
        values = [f.split(":")[2] for f in line.split(":=")[1].split()]
        cells = next(ln for ln in doc.splitlines() if ln.startswith(row)).split("|")[2:5]
        assert values == [c.strip() for c in cells if c.strip() != "—"], (values, cells)


def test_the_jig_pose_sets_the_pots_neutral_counts():
    """Calibrator.jig alone: relaxed servos, the pots read in the jig become the neutral."""
    from types import SimpleNamespace

    from ragno.bringup.calibrate import Calibrator

    pots = np.arange(500, 518, dtype=float)
    sent = []
    c = Calibrator.__new__(Calibrator)
    c.s = SimpleNamespace(request=lambda make: sent.append(make(1)))
    c.cal, c.say = convert.Calibration(), lambda m: None
    c.bench = SimpleNamespace(read=lambda: SimpleNamespace(pots=pots), c_neutral=None)
    asked = []
    c.jig(asked.append)
    assert type(sent[0]).__name__ == "Relax" and "jig" in asked[0]
    assert np.array_equal(c.neutral, pots) and np.array_equal(c.bench.c_neutral, pots)


def _chip_select_lines(tilts_deg: dict[int, tuple[float, float]]) -> list[str]:
    from ragno.bringup.doctor import Doctor

    d = Doctor.__new__(Doctor)
    d.checks, d.report = [], lambda c: None
    d._chip_selects({k: np.radians(v) for k, v in tilts_deg.items()})
    return [c.line() for c in d.checks]


def test_a_swapped_pair_is_told_from_the_press_tilts():
    """Doctor._chip_selects alone, on tilts seen in a hil run with legs lf and rm swapped:
    lm, a neighbour of lf, tilts almost as lf does and must not be taken for the partner."""
    lines = _chip_select_lines(
        {
            0: (-3.2, 0.3),
            1: (2.3, 0.1),
            2: (0.3, 0.5),
            3: (-6.4, 0.9),
            4: (3.3, -0.8),
            5: (-0.2, 5.1),
        }
    )
    assert lines[0].startswith("FAIL  chip select PC0 moves leg lf: it moves leg rm")
    assert lines[4].startswith("FAIL  chip select PC4 moves leg rm: it moves leg lf")
    assert all(ln.startswith("PASS") for ln in (lines[1], lines[2], lines[3], lines[5]))


def test_a_lone_wrong_tilt_is_unclear_not_a_swap():
    lines = _chip_select_lines({0: (-3.0, 0.0), 1: (2.3, 0.1), 3: (-6.4, 0.9), 4: (-3.3, 0.0)})
    assert lines[0].startswith("SKIP  chip select PC0 moves leg lf: unclear")
    assert lines[2].startswith("SKIP  chip select PC2 moves leg lr: the body did not tilt")
