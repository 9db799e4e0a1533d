"""Two test hosts on one machine: network namespaces joined by a veth pair (root only)."""

from __future__ import annotations

import os
import shutil
import subprocess
import uuid
from dataclasses import dataclass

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
