"""The C harness as a Python object: build it, start it, step it over its line protocol.

`hil/build/hil-harness` runs the master and the six legs in lockstep (docs/hil.md). It
talks on its stdin/stdout, one exchange per sync period of simulated time:

    harness -> host   HELLO 1 pty=/dev/pts/N link=DIR/tty quantum_us=.. sync_us=.. ...
    harness -> host   T t_us w[18] c[18] rx_us key=value...   (at t = 0, sync, 2 sync...)
    host -> harness   S pot_mv[18] switches ax_mv ay_mv gz_mv  (then it runs one period)
    host -> harness   U | P      (before an S: the serial cable pulled / put back)
    host -> harness   Q                                        (it exits)

`w` are the last pulse widths measured on the leg pins (us, 0 = no pulse for 60 ms),
`c` the end time (us) of the last pulse of each servo whose width changed, -1 if none,
`rx_us` the time the master's UART finished receiving the last byte from the pty.
"""

from __future__ import annotations

import fcntl
import glob
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ragno import REPO

ROOT = REPO
HIL_DIR = ROOT / "hil"
HARNESS = HIL_DIR / "build" / "hil-harness"
BOARD = HIL_DIR / "board.conf"
FIRMWARE_DIR = ROOT / "firmware"
MASTER_ELF = FIRMWARE_DIR / "build" / "master.elf"
LEG_ELF = FIRMWARE_DIR / "build" / "leg.elf"
TESTFW_MASTER = HIL_DIR / "build" / "testfw-master.elf"
TESTFW_LEG = HIL_DIR / "build" / "testfw-leg.elf"
TESTFW_BOARD = HIL_DIR / "testfw" / "board.conf"
# Where a Debian-style install puts simavr when pkg-config does not know it (any multiarch).
SIMAVR_LIB_GLOBS = ("/usr/lib/*/libsimavr.a", "/usr/lib/libsimavr.a", "/usr/local/lib/libsimavr.a")
SIMAVR_HEADER_DIRS = ("/usr/include/simavr", "/usr/local/include/simavr")
N_SERVOS, N_LEGS = 18, 6
SKIP_REASON = "simavr/avr-gcc not installed (make test installs them)"


class HarnessError(RuntimeError):
    """The harness could not be built or started, or it died."""


def _pkg_config(*args: str) -> str | None:
    """pkg-config's answer about simavr, None when pkg-config or simavr.pc is missing."""
    if shutil.which("pkg-config") is None:
        return None
    r = subprocess.run(["pkg-config", *args, "simavr"], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else None


def _simavr_lib_found() -> bool:
    """libsimavr.a where pkg-config says, else in the usual library folders (as hil/Makefile)."""
    libdir = _pkg_config("--variable=libdir")
    if libdir and (Path(libdir) / "libsimavr.a").exists():
        return True
    return any(glob.glob(pattern) for pattern in SIMAVR_LIB_GLOBS)


def _simavr_header_found() -> bool:
    """sim_avr.h in pkg-config's include folders, else in the usual ones."""
    flags = _pkg_config("--cflags-only-I") or ""
    dirs = [f[2:] for f in flags.split() if f.startswith("-I")] + list(SIMAVR_HEADER_DIRS)
    return any((Path(d) / "sim_avr.h").exists() for d in dirs)


def tools_missing() -> list[str]:
    """What of avr-gcc / simavr is missing on this machine (empty: all there)."""
    missing = [t for t in ("avr-gcc", "make", "cc") if shutil.which(t) is None]
    if not _simavr_lib_found():
        missing.append("libsimavr.a (libsimavr-dev)")
    if not _simavr_header_found():
        missing.append("sim_avr.h (libsimavr-dev)")
    return missing


def _make(directory: Path, *targets: str) -> None:
    r = subprocess.run(
        ["make", "-s", "-C", str(directory), *targets], capture_output=True, text=True
    )
    if r.returncode:
        raise HarnessError(
            f"make -C {directory} {' '.join(targets)} failed:\n{r.stdout[-2000:]}{r.stderr[-2000:]}"
        )


_build_lock = threading.Lock()


def build(firmware: bool = True) -> None:
    """Build the harness and its test firmware (make -C hil), and the firmware images."""
    if tools_missing():
        raise HarnessError(f"{SKIP_REASON}: missing {', '.join(tools_missing())}")
    (HIL_DIR / "build").mkdir(exist_ok=True)
    # One build at a time, also across processes (tests, services, benchmarks).
    with _build_lock, open(HIL_DIR / "build" / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        _make(HIL_DIR)
        if firmware:
            _make(FIRMWARE_DIR, "build/master.elf", "build/leg.elf")


@dataclass
class Report:
    """One T line: the state of the pins at simulated time t."""

    t: float  # s
    widths_us: np.ndarray  # 18 measured pulse widths, 0 = no pulse
    changed_t: np.ndarray  # 18 end times (s) of the last changed pulse, nan = none
    rx_t: float  # s, end of the last byte the master received; nan = none
    extra: dict[str, str] = field(default_factory=dict)

    @classmethod
    def parse(cls, line: str) -> Report:
        w = line.split()
        if len(w) < 38 + 2 or w[0] != "T":
            raise HarnessError(f"bad report line from the harness: {line!r}")
        c = np.array([float(v) for v in w[20:38]])
        rx = float(w[38])
        extra = dict(kv.split("=", 1) for kv in w[39:] if "=" in kv)
        return cls(
            t=float(w[1]) * 1e-6,
            widths_us=np.array([float(v) for v in w[2:20]]),
            changed_t=np.where(c < 0, np.nan, c * 1e-6),
            rx_t=float("nan") if rx < 0 else rx * 1e-6,
            extra=extra,
        )

    @property
    def halted(self) -> int:
        return int(self.extra.get("halted", "0"), 16)


@dataclass
class Inputs:
    """One S line: what the sensors read during the next period (millivolts)."""

    pots_mv: Sequence[float] = (2500.0,) * N_SERVOS
    switches: Sequence[bool] = (False,) * N_LEGS
    accel_x_mv: float = 2500.0
    accel_y_mv: float = 2500.0
    gyro_mv: float = 2500.0

    def line(self) -> str:
        pots = np.clip(np.rint(np.asarray(self.pots_mv, dtype=float)), 0, 6000).astype(int)
        if pots.shape != (N_SERVOS,):
            raise ValueError(f"pots_mv needs {N_SERVOS} values")
        mask = sum(1 << i for i, c in enumerate(self.switches) if c)
        body = [
            int(np.clip(round(v), 0, 6000))
            for v in (self.accel_x_mv, self.accel_y_mv, self.gyro_mv)
        ]
        return "S " + " ".join(map(str, pots)) + f" {mask} " + " ".join(map(str, body)) + "\n"


class Harness:
    """A running hil-harness process in coupled mode (see the module docstring).

    `start()` waits for HELLO and the t = 0 report; then each `step(inputs)` runs one
    sync period and returns the report at its end. `send(inputs)` / `receive()` are the
    two halves, so the caller can step its physics while the firmware runs.
    """

    def __init__(
        self,
        master_elf: Path | str = MASTER_ELF,
        leg_elf: Path | str = LEG_ELF,
        board: Path | str = BOARD,
        run_dir: Path | str | None = None,
        quantum_us: int = 5,
        sync_us: int = 10000,
        max_speed: float = 0.0,
        legs: int = N_LEGS,
        pty_link: str | None = None,
        harness: Path | str = HARNESS,
        log_path: Path | str | None = None,
        swap_cs: tuple[int, int] | None = None,
        dead_legs: Sequence[int] = (),
    ):
        self.run_dir = Path(run_dir) if run_dir else Path(tempfile.mkdtemp(prefix="ragno-hil-"))
        self._own_dir = run_dir is None
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = Path(log_path) if log_path else self.run_dir / "harness.log"
        self.cmd = [
            str(harness),
            "--master",
            str(master_elf),
            "--leg",
            str(leg_elf),
            "--board",
            str(board),
            "--run-dir",
            str(self.run_dir),
            "--quantum-us",
            str(int(quantum_us)),
            "--sync-us",
            str(int(sync_us)),
            "--legs",
            str(int(legs)),
        ]
        if max_speed > 0:
            self.cmd += ["--max-speed", repr(float(max_speed))]
        if pty_link:
            self.cmd += ["--pty-link", str(pty_link)]
        if swap_cs is not None:
            self.cmd += ["--swap-cs", f"{int(swap_cs[0])},{int(swap_cs[1])}"]
        for leg in dead_legs:
            self.cmd += ["--dead-leg", str(int(leg))]
        self.sync_s = sync_us * 1e-6
        self.proc: subprocess.Popen | None = None
        self.hello: dict[str, str] = {}
        self.report: Report | None = None
        self.bye: dict[str, str] = {}
        self._pending = False

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> Report:
        for p in (self.cmd[0], self.cmd[2], self.cmd[4], self.cmd[6]):
            if not Path(p).exists():
                raise HarnessError(f"{p} does not exist (make -C hil; make -C firmware)")
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen(
            self.cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            text=True,
            bufsize=1,
            start_new_session=False,
        )
        line = self.proc.stdout.readline()
        if not line.startswith("HELLO"):
            self.close()
            raise HarnessError(f"harness did not start: {line!r}; log: {self.log_tail()}")
        self.hello = dict(kv.split("=", 1) for kv in line.split()[2:] if "=" in kv)
        return self.receive()

    @property
    def pty(self) -> str:
        """The pty to open: the symlink in the run folder (or the /dev/pts path)."""
        link = self.hello.get("link", "-")
        return link if link != "-" else self.hello["pty"]

    def log_tail(self, n: int = 2000) -> str:
        try:
            return self.log_path.read_text()[-n:]
        except OSError:
            return ""

    def close(self) -> dict[str, str]:
        """Stop the harness (Q, then kill if it does not go); returns its BYE fields."""
        p, self.proc = self.proc, None
        if p is not None:
            try:
                if self._pending:
                    p.stdout.readline()
                p.stdin.write("Q\n")
                p.stdin.flush()
                out = p.stdout.read()
                for line in out.splitlines():
                    if line.startswith("BYE"):
                        self.bye = dict(kv.split("=", 1) for kv in line.split()[1:])
            except (BrokenPipeError, OSError, ValueError):
                pass
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            self._log.close()
        if self._own_dir:
            shutil.rmtree(self.run_dir, ignore_errors=True)
        return self.bye

    def __enter__(self) -> Harness:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ stepping
    def send(self, inputs: Inputs) -> None:
        if self.proc is None:
            raise HarnessError("harness not running")
        try:
            self.proc.stdin.write(inputs.line())
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError) as exc:
            raise HarnessError(f"harness died: {exc}; log: {self.log_tail()}") from None
        self._pending = True

    def serial_link(self, up: bool) -> None:
        """Pull the serial cable (the pty closes, its symlink goes; the firmware hears a
        silent line) or put it back (a fresh pty at the same symlink); applied before the
        next step."""
        if self.proc is None:
            raise HarnessError("harness not running")
        try:
            self.proc.stdin.write("P\n" if up else "U\n")
        except (BrokenPipeError, OSError) as exc:
            raise HarnessError(f"harness died: {exc}; log: {self.log_tail()}") from None

    def receive(self) -> Report:
        line = self.proc.stdout.readline() if self.proc else ""
        if not line:
            raise HarnessError(f"harness died; log: {self.log_tail()}")
        self._pending = False
        self.report = Report.parse(line)
        return self.report

    def step(self, inputs: Inputs) -> Report:
        self.send(inputs)
        return self.receive()

    def run_for(self, seconds: float, inputs: Inputs) -> Report:
        """Step with the same inputs for `seconds` of simulated time."""
        end = (self.report.t if self.report else 0.0) + seconds - 1e-9
        while self.report is None or self.report.t < end:
            self.step(inputs)
        return self.report
