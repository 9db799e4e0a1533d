"""`ragno calibrate`: each servo's neutral offset from its potentiometer, into the calibration file.

The pots sit on the joints, the servo horns are what is off: with the master adding offset
`o`, a reference r puts the joint at ``r + o - h`` (h: the horn's error), which the pot
reads. One leg at a time, foot in the air, the joint is brought to its reference from above
and from below (the servo's deadband stops it short either way; the mean cancels that) and
``h = o - (joint - r)``. The new offsets are pushed, the joints measured again, and the
before/after error shown per joint. The file keeps every other key; its pot model is
rewritten so the bridge reads the same joint angles (``pot_center = neutral - h / k``).

`--interactive` first asks for the jig pose: the robot relaxed, each leg put in the jig
(every joint at neutral), the pots' neutral counts are read from it.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ragno.bringup import bench as bn
from ragno.bringup.doctor import add_target_args, joint_name, load_calibration, timeout_s
from ragno.link import convert
from ragno.link import protocol as sp
from ragno.link.session import Session, SessionError
from ragno.robot.geometry import LEG_NAMES

APPROACH_US = 30.0  # each measurement approaches its pose from this far above and below
BUSY_RETRIES, BUSY_WAIT_S = 40, 0.1  # CONFIG while the previous one is written to EEPROM
DEFAULT_OUTPUT = "calibration.yaml"
OFFSET_DECIMALS, CENTER_DECIMALS = 1, 6  # in the file: offsets to 0.1 us, pot centres finer
JIG_POSE_US = sp.PULSE_NEUTRAL_US  # the jig holds every joint at neutral


class CalibrationError(Exception):
    """Calibration stopped (a fault, no answer, a joint that does not follow)."""


@dataclass
class Result:
    before_us: np.ndarray  # (18,) joint - reference with the old offsets
    after_us: np.ndarray  # (18,) the same with the new ones
    offsets_us: np.ndarray  # (18,) new offsets
    neutral_counts: np.ndarray  # (18,) pot counts at joint neutral


class Calibrator:
    def __init__(self, session: Session, cal: convert.Calibration, watchdog_ms: int, say=print):
        self.s, self.watchdog_ms, self.say = session, watchdog_ms, say
        self.neutral = bn.neutral_counts(cal)
        self.cal = cal
        self.bench = bn.Bench(session, cal)

    def use(self, offsets: np.ndarray) -> None:
        """Push offsets (pot model kept: the joint readings do not change) and verify."""
        k = self.cal.pot_us_per_count
        self.cal.offsets_us = np.asarray(offsets, dtype=float)
        self.cal.pot_center = self.neutral - self.cal.offsets_us / k
        self.bench.c_neutral = self.neutral
        sent = self.cal.config_frame(self.watchdog_ms)
        for _ in range(BUSY_RETRIES):
            ack = self.s.request(lambda q: self.cal.config_frame(self.watchdog_ms, seq=q))
            if not (isinstance(ack, sp.Nak) and ack.code == sp.NakCode.BUSY):
                break
            time.sleep(BUSY_WAIT_S)
        data = self.s.request(lambda q: sp.ConfigRead(seq=q))
        if not (isinstance(ack, sp.Ack) and isinstance(data, sp.ConfigData)):
            raise CalibrationError(f"the master did not take the configuration ({ack})")
        if not sp.config_matches(sent, data):
            raise CalibrationError("the configuration read back differs: run ragno doctor")

    def _error_at(self, pose: np.ndarray, servos: list[int]) -> np.ndarray:
        """joint - reference of `servos` at `pose`, the mean of both approaches."""
        b, errs = self.bench, []
        for side in (+1.0, -1.0):
            near = pose.copy()
            near[servos] += side * APPROACH_US
            b.move(near)
            b.move(pose)
            errs.append(b.mean_reading().joint_us[servos] - pose[servos])
        above, below = errs
        return 0.5 * (above + below)

    def _check_follows(self, pose: np.ndarray, servos: list[int]) -> None:
        b = self.bench
        up = pose.copy()
        up[servos] += APPROACH_US
        hi = b.move(up).joint_us[servos]
        lo = b.move(pose).joint_us[servos]
        for s, d in zip(servos, hi - lo, strict=True):
            if d < 0.5 * APPROACH_US:
                raise CalibrationError(
                    f"{joint_name(s)} does not follow its reference ({d:+.0f} us for "
                    f"+{APPROACH_US:g}): reversed or unpowered; run ragno doctor; stopped"
                )

    def jig(self, ask) -> None:
        """--interactive: relaxed robot, legs in the jig; the pots' neutral counts."""
        self.s.request(lambda q: sp.Relax(seq=q))
        ask("All servos are limp. Put every leg in the jig (each joint at neutral), Enter: ")
        r = self.bench.read()
        self.neutral = r.pots + (JIG_POSE_US - sp.PULSE_NEUTRAL_US) / self.cal.pot_us_per_count
        self.bench.c_neutral = self.neutral
        self.say("pot neutral counts read in the jig")

    def run(self, legs: list[int]) -> Result:
        old = self.cal.offsets_us.copy()
        before = np.full(sp.NUM_SERVOS, np.nan)
        after = np.full(sp.NUM_SERVOS, np.nan)
        new = old.copy()
        b = self.bench
        r = b.hold_here()
        if np.any(r.leg_faults):
            dead = ", ".join(LEG_NAMES[i] for i in np.flatnonzero(r.leg_faults))
            raise CalibrationError(f"legs {dead} do not answer on SPI: run ragno doctor")
        stand = bn.standing_us()
        b.move(stand)
        for leg in legs:
            servos = list(range(3 * leg, 3 * leg + 3))
            self.say(f"leg {LEG_NAMES[leg]}: lifting it, measuring ...")
            air = bn.lifted_us(leg)
            b.move(air)
            self._check_follows(air, servos)
            err = self._error_at(air, servos)
            before[servos] = err
            new[servos] = old[servos] - err
            self.use(new)
            after[servos] = self._error_at(air, servos)
            b.move(stand)
        return Result(before, after, new, self.neutral.copy())


def write_file(src: str | None, dst: Path, cal: convert.Calibration, res: Result) -> None:
    """The source file's keys with the new offsets (to 0.1 us) and the pot model."""
    doc = {}
    if src:
        doc = dict(yaml.safe_load(Path(src).read_text()) or {})
    offsets = np.round(res.offsets_us, OFFSET_DECIMALS)
    doc["offsets_us"] = [float(v) for v in offsets]
    # From the rounded offsets: the bridge's joint readings stay exactly the pots'.
    centre = res.neutral_counts - offsets / cal.pot_us_per_count
    doc["pot_center"] = [round(float(v), CENTER_DECIMALS) for v in centre]
    head = "# Ragno calibration (ragno calibrate, docs/hardware.md); read by ragno bridge.\n"
    dst.write_text(head + yaml.safe_dump(doc, sort_keys=False))
    convert.Calibration.load(dst)  # what the bridge will read must load


def table(res: Result, old: np.ndarray) -> str:
    rows = [f"{'joint':<30} {'old us':>7} {'new us':>7} {'before':>7} {'after':>7}"]
    for s in range(sp.NUM_SERVOS):
        if np.isnan(res.before_us[s]):
            continue
        rows.append(
            f"{joint_name(s):<30} {old[s]:+7.1f} {res.offsets_us[s]:+7.1f} "
            f"{res.before_us[s]:+7.1f} {res.after_us[s]:+7.1f}"
        )
    return "\n".join(rows)


# ---------------------------------------------------------------------- the command
def register(parser) -> None:
    parser.description = (
        "Find each servo's neutral offset from its potentiometer and write the calibration "
        "file the bridge reads (--calibration). Slow moves, one leg at a time, foot in the "
        "air; stops on any fault. Run ragno doctor first."
    )
    add_target_args(parser)
    parser.add_argument(
        "--output",
        default=None,
        help=f"file to write (default: the --calibration file, else {DEFAULT_OUTPUT})",
    )
    parser.add_argument(
        "--legs", default="0,1,2,3,4,5", help="legs to calibrate, 0..5 (lf lm lr rf rm rr)"
    )
    parser.add_argument(
        "--interactive", action="store_true", help="first read the pots' neutral in a jig pose"
    )
    parser.add_argument("--yes", action="store_true", help="do not ask for confirmation")
    parser.add_argument(
        "--watchdog-ms", type=int, default=sp.WATCHDOG_DEFAULT_MS, help="pushed watchdog"
    )


def _legs(text: str) -> list[int]:
    try:
        legs = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise SystemExit(f"ragno calibrate: --legs {text!r}: leg numbers 0..5") from None
    if not legs or any(not 0 <= x < sp.NUM_LEGS for x in legs):
        raise SystemExit(f"ragno calibrate: --legs {text!r}: leg numbers 0..5")
    return legs


def _confirm(args) -> bool:
    print(
        "ragno calibrate moves every leg, one at a time, slowly: its foot goes up ~2 cm.\n"
        "The body must be supported: standing on its six feet on level ground, or on a\n"
        "stand. Keep hands clear."
    )
    if args.yes:
        return True
    return input("Is the body supported? [y/N] ").strip().lower() in ("y", "yes")


def calibrate(args, device: str) -> int:
    cal = load_calibration(args.calibration)
    old = cal.offsets_us.copy()
    out = Path(args.output or args.calibration or DEFAULT_OUTPUT)
    s = Session(device, baud=args.baud, timeout_s=timeout_s(args))
    try:
        s.open()
        c = Calibrator(s, cal, args.watchdog_ms, say=lambda m: print(m, flush=True))
        c.use(cal.offsets_us)
        if args.interactive:
            c.jig(input)
        res = c.run(_legs(args.legs))
    except (CalibrationError, bn.BenchError, SessionError) as exc:
        print(f"ragno calibrate: {exc}", file=sys.stderr)
        return 1
    finally:
        if s.port is not None:
            s.request(lambda q: sp.Hold(seq=q))
        s.close()
    print(table(res, old))
    worst = np.nanmax(np.abs(res.after_us))
    write_file(args.calibration, out, cal, res)
    print(f"== wrote {out}; largest error after: {worst:.1f} us (ragno bridge --calibration {out})")
    return 0


def run(args) -> int:
    from ragno.bringup.hilrun import HilError, HilRobot

    _legs(args.legs)
    if not _confirm(args):
        print("ragno calibrate: not confirmed; nothing moved", file=sys.stderr)
        return 1
    if args.profile != "hil":
        return calibrate(args, args.device)
    print("starting the simulated hardware (ragno hil --no-bridge) ...", flush=True)
    try:
        with HilRobot(args.hil_args) as tty:
            return calibrate(args, tty)
    except HilError as exc:
        print(f"ragno calibrate: {exc}", file=sys.stderr)
        return 2
