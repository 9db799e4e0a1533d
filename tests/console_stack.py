"""A console on a real stack (sim, gait, console processes), a Zenoh watcher and Chromium.

with ConsoleStack(tmp_path, lockstep=False, camera=True) as st:
    page = st.page()        # a Playwright page on the console, console errors kept
    st.pose()               # truth/pose (x, y, yaw) as the test process sees it
    st.velocities           # [(monotonic arrival, vx, vy, wz)] on cmd/velocity
    st.gaits, st.paths      # cmd/gait (arrival, action), cmd/path waypoints
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"  # Debian's package (APT_PACKAGES in the Makefile)
RAGNO = str(Path(sys.executable).with_name("ragno"))
URL_LINE = re.compile(r"open (http://[\d.]+:\d+/)")


def browser_missing() -> str | None:
    """Why the browser tests cannot run here (None: they can)."""
    if not Path(CHROMIUM).is_file():
        return f"{CHROMIUM} missing (Debian package chromium; `make test` installs it as root)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright missing (requirements-dev.txt; `make test` installs it)"
    return None


class ConsoleStack:
    """sim + gait + console as processes on a robot name of their own, watched over Zenoh."""

    def __init__(
        self,
        workdir: Path,
        lockstep: bool = False,
        camera: bool = True,
        extra=(),
        scenario: Path | None = None,
    ):
        self.workdir, self.lockstep, self.camera = Path(workdir), lockstep, camera
        self.scenario = scenario
        self.robot = f"c{uuid.uuid4().hex[:10]}"
        self.env = {
            **os.environ,
            "RAGNO_ROBOT": self.robot,
            "MUJOCO_GL": "egl",
            "RAGNO_LOG": "INFO",
        }
        self.procs: dict[str, tuple[subprocess.Popen, Path]] = {}
        self.extra = list(extra)
        self.url = ""
        self.velocities: list[tuple[float, float, float, float]] = []
        self.gaits: list[tuple[float, int]] = []
        self.paths: list[list[tuple[float, float]]] = []
        self.track: list[tuple[float, float, float]] = []  # truth (arrival, x, y)
        self._pose = None
        self._lock = threading.Lock()
        self._pw = self._browser = None
        self.pages: list = []
        self.session = None

    # ------------------------------------------------------------------ processes
    def _start(self, name: str, *args: str) -> None:
        log = self.workdir / f"{name}.log"
        proc = subprocess.Popen(
            [RAGNO, name, *args],
            env=self.env,
            stdout=open(log, "wb"),
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.procs[name] = (proc, log)

    def log(self, name: str) -> str:
        return self.procs[name][1].read_text(errors="replace")

    def __enter__(self) -> ConsoleStack:
        try:
            return self._up()
        except BaseException:
            self.__exit__()  # what started is stopped, the Zenoh session closed
            raise

    def _up(self) -> ConsoleStack:
        import zenoh

        from ragno.msgs import keys
        from ragno.runtime import codec

        self.workdir.mkdir(parents=True, exist_ok=True)
        self.session = zenoh.open(zenoh.Config())
        r = self.robot

        def watch(spec, fn):
            def on(sample):
                fn(codec.decode(spec, sample.payload.to_bytes()))

            self.session.declare_subscriber(spec.expr(r), on)

        watch(
            keys.CMD_VELOCITY,
            lambda m: self.velocities.append((time.monotonic(), m.vx, m.vy, m.wz)),
        )
        watch(keys.CMD_GAIT, lambda m: self.gaits.append((time.monotonic(), m.action)))
        watch(keys.TRUTH_POSE, self._on_pose)
        watch(keys.CMD_PATH, lambda m: self.paths.append([(w.x, w.y) for w in m.waypoints]))
        sim = ["--lockstep"] if self.lockstep else []
        if self.camera:
            sim += ["--camera", "--camera-width", "160", "--camera-height", "120"]
        if self.scenario is not None:
            sim += ["--scenario", str(self.scenario)]
        self._start("sim", *sim)
        self._start("gait", *(["--lockstep"] if self.lockstep else []))
        self._start("console", "--port", "0", *self.extra)
        end = time.monotonic() + 60
        while time.monotonic() < end and not self.url:
            m = URL_LINE.search(self.log("console"))
            self.url = m.group(1) if m else ""
            for name, (proc, _) in self.procs.items():
                if proc.poll() is not None:
                    raise RuntimeError(
                        f"{name} exited {proc.returncode}:\n{self.log(name)[-3000:]}"
                    )
            time.sleep(0.1)
        if not self.url:
            raise RuntimeError("the console never served its page:\n" + self.log("console")[-3000:])
        if not self.wait(lambda: self._pose is not None, 60):
            raise RuntimeError("no truth/pose from the sim:\n" + self.log("sim")[-3000:])
        return self

    def __exit__(self, *exc) -> None:
        for page in self.pages:
            try:
                page.close()
            except Exception:  # noqa: BLE001 - tearing down whatever state it is in
                pass
        if self._browser is not None:
            self._browser.close()
            self._pw.stop()
        for proc, _ in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc, _ in self.procs.values():
            try:
                proc.wait(timeout=8)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)
        if self.session is not None:
            self.session.close()

    # ------------------------------------------------------------------ the robot
    def _on_pose(self, msg) -> None:
        now = time.monotonic()
        with self._lock:
            self._pose = (msg.x, msg.y, msg.yaw, now)
            self.track.append((now, msg.x, msg.y))
            if len(self.track) > 6000:
                del self.track[:2000]

    def moved_between(self, t0: float, t1: float) -> float:
        """m the body moved between the truth poses that arrived nearest t0 and t1."""
        with self._lock:
            track = list(self.track)
        a = min(track, key=lambda r: abs(r[0] - t0))
        b = min(track, key=lambda r: abs(r[0] - t1))
        return math.hypot(b[1] - a[1], b[2] - a[2])

    def pose(self) -> tuple[float, float, float]:
        with self._lock:
            return self._pose[:3]

    @staticmethod
    def wait(pred, timeout: float, interval: float = 0.02) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            time.sleep(interval)
        return bool(pred())

    def first_velocity(self, since: float, pred) -> float | None:
        """Arrival time of the first cmd/velocity after `since` with pred(vx, vy, wz)."""
        for t, vx, vy, wz in list(self.velocities):
            if t >= since and pred(vx, vy, wz):
                return t
        return None

    # ------------------------------------------------------------------ the browser
    def page(self):
        """A new Chromium page on the console; page.errors collects console errors."""
        if self._browser is None:
            from playwright.sync_api import sync_playwright

            self._pw = sync_playwright().start()
            self._browser = self._pw.chromium.launch(
                executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"]
            )
        page = self._browser.new_page(viewport={"width": 1400, "height": 900})
        page.errors = []
        page.on("console", lambda m: page.errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: page.errors.append(str(e)))
        page.goto(self.url)
        page.wait_for_function("window.__console && window.__console.me !== null", timeout=20000)
        self.pages.append(page)
        return page
