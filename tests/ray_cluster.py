"""A Ray cluster on this host for the sweep tests: `ray start --head` on loopback, every port
free-picked, its own temporary directory; stopped by its process group, never `ray stop`
(which would end every Ray on the machine)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from local_stack import free_port

START_S = 300.0  # a head on a loaded 2-core machine takes 10 s to minutes
# Ray gives its raylet a fixed 30 s to register with the GCS; on a machine loaded past
# ~30 runnable processes that can run out, and the head exits: started again.
ATTEMPTS = 3
RAY = str(Path(sys.executable).with_name("ray"))
READY = "Ray runtime started."


class RayHead:
    def __init__(self, num_cpus: int = 2):
        self.num_cpus = num_cpus
        # Short: Ray's unix sockets live under it (a socket path is at most 107 bytes).
        self.tmp = Path(tempfile.mkdtemp(prefix="ragno-ray-", dir="/tmp"))
        self.log = self.tmp / "head.log"
        self.proc: subprocess.Popen | None = None
        self.address = ""

    def _launch(self) -> None:
        port = free_port()
        ports = {
            "--node-manager-port": free_port(),
            "--object-manager-port": free_port(),
            "--ray-client-server-port": free_port(),
            "--dashboard-agent-listen-port": free_port(),
            "--dashboard-agent-grpc-port": free_port(),
            "--metrics-export-port": free_port(),
            "--runtime-env-agent-port": free_port(),
        }
        cmd = [RAY, "start", "--head", "--block", "--node-ip-address", "127.0.0.1"]
        cmd += ["--port", str(port), "--num-cpus", str(self.num_cpus)]
        cmd += ["--include-dashboard=false", "--disable-usage-stats", "--temp-dir", str(self.tmp)]
        for k, v in ports.items():
            cmd += [k, str(v)]
        self.log.write_text("")  # READY is looked for in this attempt's output only
        self.proc = subprocess.Popen(
            cmd, stdout=open(self.log, "a"), stderr=subprocess.STDOUT, start_new_session=True
        )
        self.address = f"127.0.0.1:{port}"

    def start(self) -> RayHead:
        """Start the head; returns once a driver can connect to `address`."""
        for _ in range(ATTEMPTS):
            self._launch()
            if self._wait_ready():
                return self
            self._kill()
        raise RuntimeError(f"the Ray head did not come up: {self.log.read_text()[-2000:]}")

    def _wait_ready(self) -> bool:
        """`ray start` says so once its GCS and raylet are up (a `ray status` probe, a
        Python process importing Ray, itself took over a minute at a load average of 45)."""
        deadline = time.monotonic() + START_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                return False
            if READY in self.log.read_text(errors="replace"):
                return True
            time.sleep(1)
        return False

    def _kill(self) -> None:
        if self.proc is None:
            return
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=15)
                break
            except subprocess.TimeoutExpired:
                continue
        time.sleep(1)  # then whatever of the group outlived the head (raylet, workers)
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass

    def stop(self) -> None:
        self._kill()
        shutil.rmtree(self.tmp, ignore_errors=True)
