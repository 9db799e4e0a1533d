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

START_S = 120.0  # a head on a loaded 2-core machine takes 10-40 s


class RayHead:
    def __init__(self, num_cpus: int = 2):
        self.port = free_port()
        # Short: Ray's unix sockets live under it (a socket path is at most 107 bytes).
        self.tmp = Path(tempfile.mkdtemp(prefix="ragno-ray-", dir="/tmp"))
        ports = {
            "--node-manager-port": free_port(),
            "--object-manager-port": free_port(),
            "--ray-client-server-port": free_port(),
            "--dashboard-agent-listen-port": free_port(),
            "--dashboard-agent-grpc-port": free_port(),
            "--metrics-export-port": free_port(),
            "--runtime-env-agent-port": free_port(),
        }
        ray = Path(sys.executable).with_name("ray")
        cmd = [str(ray), "start", "--head", "--block", "--node-ip-address", "127.0.0.1"]
        cmd += ["--port", str(self.port), "--num-cpus", str(num_cpus)]
        cmd += ["--include-dashboard=false", "--disable-usage-stats", "--temp-dir", str(self.tmp)]
        for k, v in ports.items():
            cmd += [k, str(v)]
        self.log = self.tmp / "head.log"
        self.proc = subprocess.Popen(
            cmd, stdout=open(self.log, "w"), stderr=subprocess.STDOUT, start_new_session=True
        )
        self.address = f"127.0.0.1:{self.port}"

    def wait_ready(self) -> None:
        """Until a driver can connect (a `ray status` probe answers)."""
        deadline = time.monotonic() + START_S
        status = [str(Path(sys.executable).with_name("ray")), "status", "--address", self.address]
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"ray start exited: {self.log.read_text()[-2000:]}")
            r = subprocess.run(status, capture_output=True, text=True, timeout=60)
            if r.returncode == 0 and "CPU" in r.stdout:
                return
            time.sleep(2)
        raise RuntimeError(f"the Ray head did not come up: {self.log.read_text()[-2000:]}")

    def stop(self) -> None:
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
        shutil.rmtree(self.tmp, ignore_errors=True)
