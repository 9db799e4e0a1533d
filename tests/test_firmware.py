"""Firmware: host unit tests, AVR builds within the chips, C vs vectors, fuzz, SPI timing."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
FW = REPO / "firmware"
BUILD = FW / "build"

needs_avr = pytest.mark.skipif(
    shutil.which("avr-gcc") is None, reason="avr-gcc not installed (make test installs it)"
)
needs_clang = pytest.mark.skipif(
    shutil.which("clang") is None, reason="clang not installed (make test installs it)"
)
needs_simavr = pytest.mark.skipif(
    not Path("/usr/include/simavr/sim_avr.h").is_file(),
    reason="libsimavr-dev not installed (make test installs it)",
)

CHIPS = {  # elf: (mcu, flash bytes, RAM bytes)
    "master.elf": ("atmega128", 128 * 1024, 4 * 1024),
    "leg.elf": ("atmega8", 8 * 1024, 1024),
}


def make(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        ["make", "--no-print-directory", "-C", str(FW), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, (
        f"make {' '.join(args)} failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    )
    return proc


def test_host_unit_tests_pass():
    out = make("test").stdout.strip().splitlines()
    m = re.fullmatch(r"(\d+) passed, 0 failed", out[-1])
    assert m, out[-5:]
    assert int(m.group(1)) >= 40


def test_c_code_matches_the_shared_vectors():
    make("build/host/test_runner")
    proc = subprocess.run(
        [str(BUILD / "host" / "test_runner"), "vectors"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stdout
    m = re.search(r"^(\d+) passed, 0 failed$", proc.stdout, re.M)
    assert m and int(m.group(1)) >= 5, proc.stdout


@needs_avr
def test_avr_images_build_and_fit():
    out = make().stdout
    for elf, (mcu, flash, ram) in CHIPS.items():
        line = next(ln for ln in out.splitlines() if ln.startswith(elf))
        used_flash, used_ram = map(int, re.findall(r"(\d+) /", line))
        assert mcu in line
        assert 0 < used_flash <= flash and 0 < used_ram <= ram, line
        size = subprocess.run(
            ["avr-size", "-C", f"--mcu={mcu}", str(BUILD / elf)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        assert re.search(rf"^Program:\s+{used_flash} bytes", size, re.M), size
        # the simavr section stays in the elf and is stripped from the flash image
        sections = subprocess.run(
            ["avr-objdump", "-h", str(BUILD / elf)], capture_output=True, text=True, check=True
        ).stdout
        assert ".mmcu" in sections
        hexfile = (BUILD / elf).with_suffix(".hex")
        hexsize = (
            subprocess.run(["avr-size", str(hexfile)], capture_output=True, text=True, check=True)
            .stdout.splitlines()[1]
            .split()
        )
        assert int(hexsize[1]) == used_flash  # .mmcu (92 B at 0x910000) is not in it


@needs_avr
def test_size_check_fails_an_oversized_image(tmp_path):
    make()
    proc = subprocess.run(
        ["make", "-C", str(FW), "size", "LEG_FLASH=1024"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode != 0
    assert "flash" in proc.stdout + proc.stderr


@needs_avr
@needs_simavr
def test_spi_distribution_time_in_simavr():
    out = make("measure").stdout
    got = dict(re.findall(r"^(\w+) ([\d.]+)$", out, re.M))
    assert got["checks_failed"] == "0"
    assert int(got["spi_bytes_per_cycle"]) == 36
    # simavr: every SPI byte takes 100 us whatever the clock (trap 6)
    assert 100 < float(got["sim_byte_period_us"]) < 130
    # real hardware (1 MHz SCK): the 18 references are out within the paper's 0.85 ms
    assert float(got["real_distribution_us"]) < 850
    assert float(got["real_total_us"]) < 1200


@needs_avr
@needs_simavr
def test_leg_image_in_simavr():
    """The ATmega8 image itself: SPI slave, 50 Hz pulses, ADC in mV, reflex."""
    out = make("leg-check").stdout
    got = dict(re.findall(r"^(\w+) (.+)$", out, re.M))
    assert got["checks_failed"] == "0", out
    # 400 transfers at random phases at the real SPI pace: no reply byte late, no link
    # error, pulses within the servo's ~8 us deadband of their references
    assert got["late_reloads"] == "0" and got["stress_link_errors"] == "0"
    assert float(got["worst_pulse_error_us"]) < 8.0
    widths = [int(w) for w in got["width_us"].split()]
    # interrupt entry waits for the running instruction: +-1 us of reading
    assert all(abs(w - want) <= 1 for w, want in zip(widths, (1200, 1500, 1900), strict=True))


@needs_clang
@pytest.mark.slow
@pytest.mark.parametrize("target", ["fuzz_parser", "fuzz_leg"])
def test_libfuzzer_bounded(target):
    proc = make("fuzz", "FUZZ_SECONDS=6", f"FUZZERS={target}", timeout=120)
    assert f"== {target}" in proc.stdout
    assert re.search(r"Done \d+ runs", proc.stdout), proc.stdout[-2000:]
