"""Two test hosts on one machine: network namespaces joined by a veth pair (root only)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path

RAGNO = str(Path(sys.executable).with_name("ragno"))

SUBNET = "10.213.{n}.{host}"  # only ever inside namespaces this fixture creates


def can_make_namespaces() -> str | None:
    """None if we can create namespaces here, else the reason we cannot."""
    if os.geteuid() != 0:
        return "network namespaces need root (CI runs as root)"
    if shutil.which("ip") is None:
        return "iproute2 is not installed (make test installs it)"
    return None


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=20)


@dataclass
class Hosts:
    """Namespaces `a` and `b` with addresses `addr_a`, `addr_b` on one /24."""

    a: str
    b: str
    addr_a: str
    addr_b: str

    def cmd(self, ns: str, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", ns, *argv]

    def delete(self) -> None:
        for ns in (self.a, self.b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=20)


def make_hosts() -> Hosts:
    tag = uuid.uuid4().hex[:6]
    n = int(tag[:2], 16) % 200 + 20
    a, b = f"ragno-a-{tag}", f"ragno-b-{tag}"
    va, vb = f"rva{tag}", f"rvb{tag}"
    hosts = Hosts(a, b, SUBNET.format(n=n, host=1), SUBNET.format(n=n, host=2))
    try:
        _ip("netns", "add", a)
        _ip("netns", "add", b)
        _ip("link", "add", va, "type", "veth", "peer", "name", vb)
        _ip("link", "set", va, "netns", a)
        _ip("link", "set", vb, "netns", b)
        for ns, dev, addr in ((a, va, hosts.addr_a), (b, vb, hosts.addr_b)):
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
    except subprocess.CalledProcessError as exc:
        hosts.delete()
        raise RuntimeError(f"could not create test hosts: {exc.stderr.strip()}") from None
    return hosts


class NsProc:
    """A process in one namespace, its output in a log; stop() ends its process group."""

    def __init__(self, hosts, ns, argv, env, log):
        self.log = log
        self._f = open(log, "wb")
        self.proc = subprocess.Popen(
            hosts.cmd(ns, argv),
            env=env,
            stdout=self._f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def stop(self) -> int:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                return self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                return self.proc.wait(timeout=5)
        return self.proc.returncode

    def output(self) -> str:
        self._f.flush()
        return self.log.read_text(errors="replace")


def robot_across(hosts: Hosts, service_env: dict, log_dir: Path, gait_via: str | None = None):
    """The robot split over two hosts: router and sim on A, the gait on B (connected through
    `gait_via`, an endpoint on B, when given, else straight to A's router). Returns the
    router's endpoint, the clients' environment and the processes (router first)."""
    endpoint = f"tcp/{hosts.addr_a}:7447"
    env = {**service_env, "RAGNO_ZENOH_MODE": "client", "RAGNO_ZENOH_CONNECT": endpoint}
    gait_env = {**env, "RAGNO_ZENOH_CONNECT": gait_via or endpoint}
    router = [RAGNO, "router", "--listen", endpoint]
    procs = [
        NsProc(hosts, hosts.a, router, service_env, log_dir / "router.log"),
        NsProc(hosts, hosts.a, [RAGNO, "sim"], env, log_dir / "sim.log"),
        NsProc(hosts, hosts.b, [RAGNO, "gait"], gait_env, log_dir / "gait.log"),
    ]
    return endpoint, env, procs
