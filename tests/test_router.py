"""`ragno router`: clients that only know the router's endpoint find each other through it."""

from __future__ import annotations

import json
import socket
import time

import zenoh
from conftest import wait_until

from ragno.cli.params import alive, query


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_services_meet_through_the_router(start_service, robot_name):
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    client_env = {
        "RAGNO_ZENOH_MODE": "client",
        "RAGNO_ZENOH_CONNECT": endpoint,
        "RAGNO_ZENOH_MULTICAST": "0",
    }
    svc = start_service("reflex", env=client_env)  # before the router: it must wait
    time.sleep(0.5)
    router = start_service("router", "--listen", endpoint, "--no-multicast")
    assert wait_until(lambda: _listening(port), 15), router.output()
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    try:
        assert wait_until(lambda: "reflex" in alive(session, robot_name, 0.5), 15), (
            svc.output() + router.output()
        )
        assert query(session, robot_name, "reflex", None, 3.0)["params"]["missed_grace_s"]
    finally:
        session.close()
    assert svc.terminate()[0] == 0
    rc, took = router.terminate()
    assert rc == 0 and took < 2.0, router.output()


def test_client_mode_without_endpoint_is_a_clear_error(start_service):
    svc = start_service("reflex", env={"RAGNO_ZENOH_MODE": "client", "RAGNO_ZENOH_CONNECT": ""})
    assert svc.proc.wait(timeout=20) == 2
    assert "client mode needs a router" in svc.output()
