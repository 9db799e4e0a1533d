"""`ragno doctor`: the bring-up check, one line per check, passed or failed with what to do.

Run it first on a new robot (docs/hardware.md). The order follows the signal path: the
serial device, the master, its firmware, its configuration, each leg on SPI, each
potentiometer, each joint's motion (one leg at a time, in the air), the foot switches,
which leg each chip select really moves, the inclinometer, the link's rate. The robot
stands on the ground (the chip-select check tilts the body); the moves are slow.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np

from ragno.bringup import bench as bn
from ragno.link import convert
from ragno.link import protocol as sp
from ragno.link.session import DeviceMissing, Session, SessionError
from ragno.robot import kinematics
from ragno.robot.geometry import LEG_NAMES

JOINT_NAMES = kinematics.JOINT_NAMES
CS_PINS = tuple(f"PC{i}" for i in range(sp.NUM_LEGS))  # the master's chip selects, per leg
POT_RAIL = 8  # counts from either end of the ADC: a pot there is unplugged or shorted
POT_LIMIT_MARGIN_US = 50.0  # a joint this far beyond its servo range is not where it can be
MOVE_US = 80.0  # the follow test's move (~9 deg)
FOLLOWS = 0.5  # the pot moved at least this fraction of the move, the right way
OFFSET_MAX_US = 25.0  # a joint this far from its reference in the air needs calibrating
PRESS_M = 0.02  # the chip-select check presses one foot this far down
TILT_MIN_RAD = np.radians(0.4)  # smaller tilts tell nothing (body supported?)
SAME_WAY = 0.5  # cos between a press's tilt and the one its leg gives: at most 60 deg apart
LEVEL_MAX_RAD = np.radians(5.0)  # standing on level ground reads within this of level
RATE_EXCHANGES = 50
MIN_RATE_HZ = 40.0  # the bridge polls at 50 Hz
MAX_RTT_MS = 40.0
# The simulated hardware runs below real time on a loaded machine, and its link with it (the
# hil's own bridge waits 500 ms for a reply): its link is judged by what it can do.
HIL_MIN_RATE_HZ, HIL_MAX_RTT_MS, HIL_TIMEOUT_MS = 5.0, 500.0, 2000.0


@dataclass
class Check:
    name: str
    ok: bool | None  # None: not checked (named why)
    detail: str = ""
    fix: str = ""

    def line(self) -> str:
        tag = {True: "PASS", False: "FAIL", None: "SKIP"}[self.ok]
        text = f"{tag}  {self.name}" + (f": {self.detail}" if self.detail else "")
        return text + (f"\n      -> {self.fix}" if self.fix and self.ok is not True else "")


def joint_name(servo: int) -> str:
    return f"leg {LEG_NAMES[servo // 3]} {JOINT_NAMES[servo % 3]} (servo {servo})"


class Doctor:
    """Runs the checks on `session`; `report(check)` sees each as it is decided."""

    def __init__(
        self,
        session: Session,
        cal: convert.Calibration,
        watchdog_ms: int,
        report,
        link_limits: tuple[float, float] = (MIN_RATE_HZ, MAX_RTT_MS),
    ):
        self.s, self.cal, self.watchdog_ms = session, cal, watchdog_ms
        self.min_rate_hz, self.max_rtt_ms = link_limits
        self.report = report
        self.checks: list[Check] = []
        self.bench = bn.Bench(session, cal, log=lambda *_: None)

    def add(self, name, ok, detail="", fix="") -> bool:
        c = Check(name, None if ok is None else bool(ok), detail, fix)
        self.checks.append(c)
        self.report(c)
        return bool(ok)

    @property
    def failed(self) -> list[Check]:
        return [c for c in self.checks if c.ok is False]

    # ------------------------------------------------------------------ the checks
    def run(self) -> list[Check]:
        if not self._open() or not self._answers() or not self._versions():
            return self.checks
        if not self._configuration():
            return self.checks
        r = self.bench.read()
        alive = self._legs(r)
        self._pots(r, alive)
        try:
            self._motion(alive)
        except bn.BenchError as exc:
            self.add("moves", False, str(exc), "find the fault named, then run ragno doctor again")
        finally:
            self.bench.hold()
        self._link_rate()
        return self.checks

    def _open(self) -> bool:
        try:
            self.s.open()
        except DeviceMissing as exc:
            return self.add(
                "serial device opens",
                False,
                str(exc),
                "plug in / power the Bluetooth module, bind it (rfcomm bind), or give --device",
            )
        except SessionError as exc:
            return self.add(
                "serial device opens",
                False,
                str(exc),
                "is another program (ragno bridge) using it? do you have the rights (dialout)?",
            )
        return self.add("serial device opens", True, self.s.url)

    def _answers(self) -> bool:
        token = 0x52474E4F
        pong = self.s.request(lambda seq: sp.Ping(token=token, seq=seq))
        ok = isinstance(pong, sp.Pong) and pong.token == token
        return self.add(
            "master answers",
            ok,
            "PONG" if ok else "no PONG to a PING",
            "power the master; check the baud rate (115200), TX/RX crossed, the master's image "
            "(make -C firmware flash)",
        )

    def _versions(self) -> bool:
        vi = self.s.request(lambda seq: sp.Version(seq=seq))
        if not isinstance(vi, sp.VersionInfo):
            return self.add("firmware version", False, "no answer to VERSION", "reflash the master")
        fw = f"firmware {vi.fw_major}.{vi.fw_minor}.{vi.fw_patch}"
        if vi.protocol != sp.PROTOCOL_VERSION:
            return self.add(
                "firmware and protocol versions match",
                False,
                f"{fw} speaks protocol v{vi.protocol}, this host v{sp.PROTOCOL_VERSION}",
                "flash this checkout's firmware: make -C firmware flash",
            )
        schema = "" if vi.schema_crc == sp.SCHEMA_CRC else " (built from another protocol text)"
        return self.add(
            "firmware and protocol versions match",
            True,
            f"{fw}, protocol v{vi.protocol}{schema}",
        )

    def _configuration(self) -> bool:
        cfg = self.cal.config_frame(self.watchdog_ms)
        ack = None
        for _ in range(20):  # NAK BUSY while a previous CONFIG is still written to EEPROM
            ack = self.s.request(lambda seq: self.cal.config_frame(self.watchdog_ms, seq=seq))
            if not (isinstance(ack, sp.Nak) and ack.code == sp.NakCode.BUSY):
                break
            time.sleep(0.1)
        data = self.s.request(lambda seq: sp.ConfigRead(seq=seq))
        ok = isinstance(ack, sp.Ack) and isinstance(data, sp.ConfigData)
        ok = ok and sp.config_matches(cfg, data)
        return self.add(
            "pushed configuration reads back",
            ok,
            f"crc 0x{sp.config_crc(cfg):04X}" if ok else f"sent {cfg}, answer {ack}, read {data}",
            "check the calibration file's limits; an EEPROM error: replace the master",
        )

    def _legs(self, r: bn.Reading) -> np.ndarray:
        alive = ~r.leg_faults
        for i, name in enumerate(LEG_NAMES):
            self.add(
                f"leg {name} answers on SPI (chip select {CS_PINS[i]})",
                bool(alive[i]),
                "" if alive[i] else "no valid transfer (CRC-8) from its controller",
                f"power leg {name}'s board; check its chip-select wire {CS_PINS[i]}, SCK, MOSI, "
                "MISO and ground; reflash it (make -C firmware flash-leg)",
            )
        return alive

    def _pots(self, r: bn.Reading, alive: np.ndarray) -> None:
        lo = sp.PULSE_MIN_US - POT_LIMIT_MARGIN_US
        hi = sp.PULSE_MAX_US + POT_LIMIT_MARGIN_US
        bad = []
        for s in range(sp.NUM_SERVOS):
            if not alive[s // 3]:
                continue
            c, us = r.pots[s], r.joint_us[s]
            if c < POT_RAIL or c > sp.ADC_MAX - POT_RAIL:
                bad.append(f"{joint_name(s)} reads {c:.0f} counts (at the rail)")
            elif not lo <= us <= hi:
                bad.append(f"{joint_name(s)} reads {us:.0f} us, outside the joint's range")
        self.add(
            "potentiometers in range",
            not bad,
            "; ".join(bad) or f"{int(alive.sum()) * 3} joints",
            "check the pot's wiper and supply wires, and that it is fixed to its joint",
        )

    # ------------------------------------------------------------------ motion
    def _motion(self, alive: np.ndarray) -> None:
        b = self.bench
        b.hold_here()
        stand = bn.standing_us()
        r = b.move(stand)
        self._switches_closed(r, alive)
        base = b.mean_reading()
        self._inclinometer(base)
        for leg in np.flatnonzero(alive):
            self._leg_in_air(int(leg), stand)
        bent = [c.name for c in self.checks if c.ok is False and "follows" in c.name]
        if not np.all(alive) or bent:
            why = "a dead leg" if not np.all(alive) else "a joint that does not follow"
            self.add(
                "chip selects move their own legs",
                None,
                f"not checked: {why} bends the stance the check relies on",
                "fix the failures above, then run ragno doctor again",
            )
            return
        tilts = {leg: self._tilt_of_press(leg, stand, base) for leg in range(sp.NUM_LEGS)}
        self._chip_selects(tilts)

    def _switches_closed(self, r: bn.Reading, alive: np.ndarray) -> None:
        open_ = [LEG_NAMES[i] for i in range(sp.NUM_LEGS) if alive[i] and not r.switches[i]]
        self.add(
            "foot switches closed on the ground",
            not open_,
            f"open: {', '.join(open_)}" if open_ else "",
            "check the switch's wire to PD2 of that leg's board and its lever",
        )

    def _leg_in_air(self, leg: int, stand: np.ndarray) -> None:
        b, name = self.bench, LEG_NAMES[leg]
        air = bn.lifted_us(leg)
        r = b.move(air)
        self.add(
            f"leg {name} foot switch open in the air",
            not r.switches[leg],
            "" if not r.switches[leg] else "still closed with the foot lifted",
            "the switch sticks or its wire is shorted to ground",
        )
        before = b.mean_reading()
        servos = range(3 * leg, 3 * leg + 3)
        for s in servos:
            self._offset(s, before.joint_us[s] - air[s])
        target = air.copy()
        target[list(servos)] += MOVE_US
        b.move(target)
        after = b.mean_reading()
        b.move(air)
        for s in servos:
            self._follows(s, after.joint_us[s] - before.joint_us[s])
        b.move(stand)

    def _offset(self, s: int, err: float) -> None:
        self.add(
            f"{joint_name(s)} at its reference",
            abs(err) <= OFFSET_MAX_US,
            f"{err:+.0f} us",
            "its horn is off neutral: run ragno calibrate",
        )

    def _follows(self, s: int, moved: float) -> None:
        ratio = moved / MOVE_US
        if ratio >= FOLLOWS:
            self.add(f"{joint_name(s)} follows a move", True, f"{moved:+.0f} us for +{MOVE_US:g}")
        elif ratio <= -FOLLOWS:
            self.add(
                f"{joint_name(s)} follows a move",
                False,
                f"REVERSED: the joint moved {moved:+.0f} us for +{MOVE_US:g} us",
                "the servo is mounted the other way round (or its pot's outer wires are "
                "swapped): remount it",
            )
        else:
            self.add(
                f"{joint_name(s)} follows a move",
                False,
                f"does not follow: {moved:+.0f} us for +{MOVE_US:g} us",
                "servo unpowered, its signal wire off its pin, or the horn slips",
            )

    def _tilt_of_press(self, leg: int, stand: np.ndarray, base: bn.Reading):
        """Press leg's foot down: the body's (roll, pitch) change, None when it did not tilt."""
        b = self.bench
        b.move(bn.lifted_us(leg, -PRESS_M))
        r = b.mean_reading()
        b.move(stand)
        tilt = np.array([r.roll - base.roll, r.pitch - base.pitch])
        return None if np.linalg.norm(tilt) < TILT_MIN_RAD else tilt

    def _chip_selects(self, tilts: dict[int, np.ndarray | None]) -> None:
        """Pressing a foot down raises the body's corner over it: the tilt (roll, pitch)
        points along (y, -x) of that foot. A leg whose tilt points the wrong way (cos < 0)
        and a leg whose tilt points at the first, and back, are a swapped pair; a tilt
        that points roughly its own way (cos >= SAME_WAY) is right."""
        feet = kinematics.feet_body(kinematics.standing_joints())[:, :2]
        expected = np.stack([feet[:, 1], -feet[:, 0]], axis=1)
        expected /= np.linalg.norm(expected, axis=1, keepdims=True)
        cos = {leg: expected @ (t / np.linalg.norm(t)) for leg, t in tilts.items() if t is not None}
        for leg in range(sp.NUM_LEGS):
            name = f"chip select {CS_PINS[leg]} moves leg {LEG_NAMES[leg]}"
            if leg not in cos:
                self.add(name, None, "the body did not tilt", "stand the robot on the ground")
                continue
            c = cos[leg]
            tilt = np.degrees(tilts[leg])
            seen = f"tilt roll {tilt[0]:+.1f}, pitch {tilt[1]:+.1f} deg"
            # partners: legs this press tilts towards whose own press tilts towards this one
            partners = [o for o in cos if o != leg and c[o] >= SAME_WAY and cos[o][leg] >= SAME_WAY]
            other = max(partners, key=lambda o: c[o] + cos[o][leg]) if partners else None
            if c[leg] >= SAME_WAY:
                self.add(name, True, seen)
            elif c[leg] < 0 and other is not None:
                self.add(
                    name,
                    False,
                    f"it moves leg {LEG_NAMES[other]} ({seen})",
                    f"swap the chip-select wires {CS_PINS[leg]} and {CS_PINS[other]} "
                    f"(legs {LEG_NAMES[leg]} and {LEG_NAMES[other]})",
                )
            else:
                self.add(
                    name,
                    None,
                    f"unclear: {seen}",
                    "stand the robot on level ground and run ragno doctor again",
                )

    def _inclinometer(self, r: bn.Reading) -> None:
        railed = any(c < POT_RAIL or c > sp.ADC_MAX - POT_RAIL for c in r.accel_counts)
        level = abs(r.roll) <= LEVEL_MAX_RAD and abs(r.pitch) <= LEVEL_MAX_RAD
        self.add(
            "inclinometer reads gravity",
            level and not railed,
            f"roll {np.degrees(r.roll):+.1f} deg, pitch {np.degrees(r.pitch):+.1f} deg"
            f" (counts {r.accel_counts[0]}, {r.accel_counts[1]})",
            "on level ground it must read level: check its supply, ADC0/ADC1 wires, its zero "
            "(accel_zero in the calibration file)",
        )

    def _link_rate(self) -> None:
        self.s.rtts.clear()
        t0 = time.monotonic()
        got = sum(self.s.measurement() is not None for _ in range(RATE_EXCHANGES))
        rate = got / (time.monotonic() - t0)
        rtt = np.array(self.s.rtts) * 1000.0
        p50 = float(np.percentile(rtt, 50)) if rtt.size else float("nan")
        p95 = float(np.percentile(rtt, 95)) if rtt.size else float("nan")
        self.add(
            "link rate and round trip",
            got == RATE_EXCHANGES and rate >= self.min_rate_hz and p95 <= self.max_rtt_ms,
            f"{rate:.1f} exchanges/s, round trip p50 {p50:.1f} ms, p95 {p95:.1f} ms, "
            f"{RATE_EXCHANGES - got} lost",
            f"at least {self.min_rate_hz:g}/s and p95 <= {self.max_rtt_ms:g} ms are needed: "
            "check the "
            "Bluetooth module's baud rate and signal, move it away from the motors' wiring",
        )


# ---------------------------------------------------------------------- the command
def add_target_args(parser) -> None:
    """--device / --profile hil / --calibration: shared by doctor and calibrate."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--device",
        default="/dev/rfcomm0",
        help="the master's serial device or pyserial URL (default /dev/rfcomm0)",
    )
    where.add_argument(
        "--profile",
        choices=("hil",),
        help="hil: run the simulated hardware (ragno hil --no-bridge) and check that",
    )
    parser.add_argument(
        "--hil-args",
        default="",
        help="with --profile hil: extra `ragno hil` flags, e.g. '--dead-legs 2'",
    )
    parser.add_argument(
        "--calibration",
        default=None,
        help="the bridge's calibration file (YAML; default: none, the built-in defaults)",
    )
    parser.add_argument("--baud", type=int, default=sp.BAUD, help=f"baud rate ({sp.BAUD})")
    parser.add_argument(
        "--timeout-ms",
        type=float,
        default=None,
        help=f"reply timeout per order (500 ms; --profile hil {HIL_TIMEOUT_MS:g} ms)",
    )


def register(parser) -> None:
    parser.description = (
        "Bring-up check of the robot (or of the simulated hardware with --profile hil): "
        "each line PASS or FAIL with what to do; exit 1 when anything fails. The robot "
        "stands on level ground; its legs move slowly, one at a time."
    )
    add_target_args(parser)
    parser.add_argument(
        "--watchdog-ms",
        type=int,
        default=sp.WATCHDOG_DEFAULT_MS,
        help=f"the command watchdog pushed with the configuration ({sp.WATCHDOG_DEFAULT_MS})",
    )
    parser.add_argument(
        "--min-rate-hz",
        type=float,
        default=None,
        help=f"the link must do this many exchanges/s ({MIN_RATE_HZ:g}; hil {HIL_MIN_RATE_HZ:g})",
    )
    parser.add_argument(
        "--max-rtt-ms",
        type=float,
        default=None,
        help=f"round trip p95 at most (ms; {MAX_RTT_MS:g}; hil {HIL_MAX_RTT_MS:g})",
    )


def timeout_s(args) -> float:
    """The reply timeout: given, else the real link's or the simulated one's."""
    if args.timeout_ms is not None:
        return args.timeout_ms / 1000.0
    return (HIL_TIMEOUT_MS if args.profile == "hil" else 500.0) / 1000.0


def load_calibration(path: str | None) -> convert.Calibration:
    try:
        return convert.Calibration.load(path)
    except (convert.ConversionError, OSError) as exc:
        raise SystemExit(f"ragno: calibration file: {exc}") from None


def run(args) -> int:
    from ragno.bringup.hilrun import HilError, HilRobot

    cal = load_calibration(args.calibration)
    hil = args.profile == "hil"
    rate, rtt = (HIL_MIN_RATE_HZ, HIL_MAX_RTT_MS) if hil else (MIN_RATE_HZ, MAX_RTT_MS)
    limits = (
        rate if args.min_rate_hz is None else args.min_rate_hz,
        rtt if args.max_rtt_ms is None else args.max_rtt_ms,
    )

    def check(device: str) -> int:
        s = Session(device, baud=args.baud, timeout_s=timeout_s(args))
        doc = Doctor(s, cal, args.watchdog_ms, lambda c: print(c.line(), flush=True), limits)
        try:
            doc.run()
        finally:
            s.close()
        bad = doc.failed
        print(f"== {len(doc.checks) - len(bad)} passed, {len(bad)} failed")
        return 1 if bad else 0

    if args.profile != "hil":
        return check(args.device)
    print("starting the simulated hardware (ragno hil --no-bridge) ...", flush=True)
    try:
        with HilRobot(args.hil_args) as tty:
            return check(tty)
    except HilError as exc:
        print(f"ragno doctor: {exc}", file=sys.stderr)
        return 2
