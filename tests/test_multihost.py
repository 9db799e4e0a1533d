"""Several hosts: a router on host A, services on host B reach it through a veth link."""

from __future__ import annotations

import os
import signal
import subprocess

import pytest
from conftest import RAGNO, wait_until
from netns import can_make_namespaces, make_hosts

pytestmark = pytest.mark.skipif(can_make_namespaces() is not None,
                                reason=can_make_namespaces() or "")


@pytest.fixture
def hosts():
    h = make_hosts()
    yield h
    h.delete()


class NsProc:
    def __init__(self, hosts, ns, argv, env, log):
        self.log = log
        self._f = open(log, "wb")
        self.proc = subprocess.Popen(hosts.cmd(ns, argv), env=env, stdout=self._f,
                                     stderr=subprocess.STDOUT, start_new_session=True)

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


def test_service_on_another_host_through_the_router(hosts, service_env, tmp_path, robot_name):
    endpoint = f"tcp/{hosts.addr_a}:7447"
    env = {**service_env, "RAGNO_ZENOH_MODE": "client", "RAGNO_ZENOH_CONNECT": endpoint}
    router = NsProc(hosts, hosts.a, [RAGNO, "router", "--listen", endpoint], service_env,
                    tmp_path / "router.log")
    reflex = NsProc(hosts, hosts.b, [RAGNO, "reflex"], env, tmp_path / "reflex.log")
    try:
        # A client on host A (beside the router) sees the service that runs on host B.
        def answered() -> bool:
            r = subprocess.run(hosts.cmd(hosts.a, [RAGNO, "params", "reflex", "--timeout", "1"]),
                               env=env, capture_output=True, text=True, timeout=30)
            return r.returncode == 0 and "missed_grace_s" in r.stdout
        assert wait_until(answered, 30, 0.5), reflex.output() + router.output()
    finally:
        assert reflex.stop() == 0, reflex.output()
        assert router.stop() == 0, router.output()
