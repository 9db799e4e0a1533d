"""The HIL harness alone: seven cores boot, the pty link, pulses, ADC, switches, watchdog."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import serial
from ragno.services.hil import harness as hh
from ragno.services.hil import signals

from ragno.link import convert
from ragno.link import protocol as sp
from ragno.robot import kinematics

pytestmark = pytest.mark.skipif(bool(hh.tools_missing()), reason=hh.SKIP_REASON)
# The SPI interrupt delays the Timer1 compare interrupt that makes the edges, so a pulse
# deviates by a few microseconds (docs/hil.md has the figures); the bound is above that.
JITTER_US = 12.0


@pytest.fixture(scope="module")
def built():
    hh.build()


class Link:
    """The host end of the pty, stepped together with the harness."""

    def __init__(self, h: hh.Harness, inputs: hh.Inputs | None = None):
        self.h = h
        self.inputs = inputs or hh.Inputs()
        self.port = serial.Serial(h.pty, sp.BAUD, timeout=0)
        self.parser = sp.FrameParser()
        self.frames: list[sp.Frame] = []
        self.seq = 0

    def step(self, n: int = 1) -> hh.Report:
        for _ in range(n):
            r = self.h.step(self.inputs)
            self.frames += self.parser.feed(self.port.read(4096))
        return r

    def send(self, frame_cls, **fields) -> int:
        self.seq = (self.seq + 1) & 0xFF
        self.port.write(frame_cls(seq=self.seq, **fields).encode())
        return self.seq

    def request(self, frame_cls, reply_cls, max_s: float = 0.2, **fields) -> sp.Frame:
        seq = self.send(frame_cls, **fields)
        end = self.h.report.t + max_s
        while self.h.report.t < end:
            self.step()
            for f in self.frames:
                if isinstance(f, reply_cls) and f.seq == seq:
                    self.frames.remove(f)
                    return f
        raise AssertionError(
            f"no {reply_cls.__name__} to seq {seq} within {max_s} s "
            f"(got {self.frames}); log: {self.h.log_tail()}"
        )

    def set_refs(self, pulses, modes=(sp.ReflexMode.STANCE,) * 6) -> None:
        self.send(sp.SetRefs, pulses_us=[int(round(p)) for p in pulses], modes=list(modes))

    def close(self) -> None:
        self.port.close()


@pytest.fixture
def link(built, tmp_path):
    h = hh.Harness(run_dir=tmp_path / "run", sync_us=2000)
    h.start()
    lk = Link(h)
    lk.step(5)  # 10 ms: both chips are up
    yield lk
    lk.close()
    bye = h.close()
    assert bye.get("halted") == "0x00", bye


def test_boot_ping_version(link):
    assert link.h.hello["legs"] == "6"
    assert link.h.pty == str(link.h.run_dir / "tty")
    pong = link.request(sp.Ping, sp.Pong, token=0xC0FFEE)
    assert pong.token == 0xC0FFEE
    v = link.request(sp.Version, sp.VersionInfo)
    assert v.protocol == sp.PROTOCOL_VERSION and v.schema_crc == sp.SCHEMA_CRC
    assert link.h.report.halted == 0


def test_a_healthy_boot_is_clean(link):
    # The master's first SPI cycles may beat the legs' start-up: inside its boot window
    # that is not latched as LEG_LINK, so the first measurement reports no error at all.
    m = link.request(sp.StateRequest, sp.Measurement)
    assert m.errors == 0 and not any(m.leg_faults), m
    link.step(100)  # well past the boot window (100 ms)
    m = link.request(sp.StateRequest, sp.Measurement)
    assert m.errors == 0 and not any(m.leg_faults), m
    assert not m.status & sp.Status.WATCHDOG, m  # not armed before the first order


def test_set_refs_become_pulses_on_the_leg_pins(link):
    refs = 1000 + 60 * np.arange(18)
    link.set_refs(refs)
    r = link.step(30)  # 60 ms: an order waits up to two servo frames
    assert np.allclose(r.widths_us, refs, atol=JITTER_US), r.widths_us - refs
    assert int(r.extra["unrouted"]) == 0 and int(r.extra["contention"]) == 0
    # The same references again: nothing changes any more.
    changed = r.changed_t.copy()
    link.set_refs(refs)
    r = link.step(20)
    assert np.array_equal(r.changed_t, changed)
    assert np.allclose(r.widths_us, refs, atol=JITTER_US)


def test_adc_injection_reaches_the_measurement_frame(link):
    lim = kinematics.JOINT_LIMITS_18
    q = lim[:, 0] + np.linspace(0.05, 0.95, 18) * (lim[:, 1] - lim[:, 0])
    ax, ay, wz = 2.0, -1.5, 0.3
    link.inputs = hh.Inputs(
        pots_mv=signals.pots_mv(q),
        accel_x_mv=signals.accel_mv(ax, ay)[0],
        accel_y_mv=signals.accel_mv(ax, ay)[1],
        gyro_mv=signals.gyro_mv(wz),
    )
    link.step(20)  # the legs sample their pots, the master its sensors
    m = link.request(sp.StateRequest, sp.Measurement)
    cal = convert.Calibration()
    want_pots = (
        cal.pot_center
        + (kinematics.angles_to_pulses_us(q) - convert.POT_CENTER_US) / cal.pot_us_per_count
    )
    assert np.allclose(m.pots, want_pots, atol=1.0), np.asarray(m.pots) - want_pots
    assert abs(m.accel_x - (511.5 + ax / 9.81 * 200)) <= 1.0
    assert abs(m.accel_y - (511.5 + ay / 9.81 * 200)) <= 1.0
    assert abs(m.gyro - (511.5 + wz * cal.gyro_counts_per_rad_s)) <= 1.0


def test_foot_switch_in_swing_blocks_the_leg_within_one_servo_period(link):
    base = np.full(18, 1500.0)
    modes = [sp.ReflexMode.SWING] + [sp.ReflexMode.STANCE] * 5
    link.set_refs(base, modes)
    link.step(25)
    # Leg 0's switch closes at t0 while the host keeps moving leg 0's references.
    t0 = link.h.report.t
    link.inputs = hh.Inputs(switches=[True] + [False] * 5)
    for k in range(1, 16):  # 90 ms of ramps, one order per 6 ms
        refs = base.copy()
        refs[0:6] += 20 * k  # leg 1 (stance, switch open) follows
        link.set_refs(refs, modes)
        link.step(3)
    r = link.step(25)  # an order waits up to two frames (docs/hil.md)
    m = link.request(sp.StateRequest, sp.Measurement)
    assert m.blocked[0] and not any(m.blocked[1:]), m
    assert m.foot_switches[0] and not any(m.leg_faults) and not m.errors, m
    # Leg 0 stopped following within one 20 ms servo frame of the switch closing;
    # leg 1 went on to the end of the ramp.
    assert np.all(r.changed_t[0:3] <= t0 + 0.020 + 0.003), (r.changed_t[:6], t0)
    assert np.all(r.widths_us[0:3] < 1500 + 20 * 5), r.widths_us[:3]
    assert np.allclose(r.widths_us[3:6], 1500 + 20 * 15, atol=JITTER_US), r.widths_us[3:6]
    # RELEASE clears the block and the leg follows again.
    refs = base + 200
    link.set_refs(refs, [sp.ReflexMode.RELEASE] + [sp.ReflexMode.STANCE] * 5)
    link.inputs = hh.Inputs()
    link.step(25)
    m = link.request(sp.StateRequest, sp.Measurement)
    assert not any(m.blocked)
    assert np.allclose(link.h.report.widths_us, refs, atol=JITTER_US)


def test_watchdog_holds_the_stance_when_orders_stop(link):
    refs = 1500 + 20 * np.arange(18)
    for _ in range(5):
        link.set_refs(refs)
        link.step(5)
    m = link.request(sp.StateRequest, sp.Measurement)
    assert not m.status & sp.Status.WATCHDOG
    link.step(200)  # 400 ms without an order (watchdog 250 ms)
    r = link.h.report
    assert np.allclose(r.widths_us, refs, atol=JITTER_US)  # still pulsing: holding, not limp
    # A STATE_REQUEST is not a servo order: it does not re-arm the watchdog.
    m = link.request(sp.StateRequest, sp.Measurement)
    assert m.errors & sp.Errors.WATCHDOG_TRIPPED, m
    assert m.status & sp.Status.WATCHDOG, m
    for _ in range(20):  # a host that only polls: still tripped
        link.step(5)
        m = link.request(sp.StateRequest, sp.Measurement)
    assert m.status & sp.Status.WATCHDOG, m
    link.set_refs(refs)  # the next servo order re-arms it
    link.step(5)
    m = link.request(sp.StateRequest, sp.Measurement)
    assert not m.status & sp.Status.WATCHDOG, m


def test_parallel_runs_do_not_collide(built, tmp_path):
    hs = [hh.Harness(run_dir=tmp_path / f"run{i}", sync_us=5000) for i in range(2)]
    tokens = {}

    def one(i: int) -> None:
        with hs[i] as h:
            lk = Link(h)
            lk.step(2)
            tokens[i] = lk.request(sp.Ping, sp.Pong, token=1000 + i).token
            lk.close()

    threads = [threading.Thread(target=one, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert tokens == {0: 1000, 1: 1001}
    assert hs[0].hello["pty"] != hs[1].hello["pty"]


def test_test_firmware_spi_routing_and_pwm(built, tmp_path):
    """The harness's own firmware: SPI by chip select, hardware PWM (timer mode 14)."""
    pots = 200 + 100 * np.arange(18)
    inputs = hh.Inputs(pots_mv=pots, accel_x_mv=1000, accel_y_mv=2000, gyro_mv=3000)
    with hh.Harness(
        master_elf=hh.TESTFW_MASTER,
        leg_elf=hh.TESTFW_LEG,
        board=hh.TESTFW_BOARD,
        run_dir=tmp_path / "run",
    ) as h:
        port = serial.Serial(h.pty, sp.BAUD, timeout=0)
        h.run_for(0.02, inputs)
        port.write(b"P")
        h.run_for(0.01, inputs)
        assert port.read(10) == b"p"
        refs = 1000 + 50 * np.arange(18)
        port.write(b"R" + np.asarray(refs, "<u2").tobytes())
        r = h.run_for(0.06, inputs)
        assert port.read(10) == b"r"
        # OC1A (servo 0 of each leg) is timer hardware: OCR1A + 1 counts high.
        assert np.allclose(r.widths_us[0::3], refs[0::3] + 1, atol=0.5)
        assert np.allclose(r.widths_us, refs, atol=JITTER_US)
        port.write(b"M")
        h.run_for(0.02, inputs)
        got = port.read(100)
        assert got[:1] == b"m" and len(got) == 49
        legs = np.frombuffer(got[1:43], dtype=np.uint8).reshape(6, 7)
        pots_read = legs[:, 1:].copy().view("<u2").reshape(18)
        assert np.array_equal(pots_read, (pots * 1023) // 5000)
        assert list(np.frombuffer(got[43:49], "<u2")) == [204, 409, 613]
        port.close()
