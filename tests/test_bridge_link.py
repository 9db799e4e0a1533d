"""The bridge's serial link alone: request/response, resync, missing or vanishing devices, bench."""

from __future__ import annotations

import json
import subprocess
import time

import pytest
from conftest import RAGNO, wait_until
from ragno.services.bridge.link import DeviceMissing, LinkError, SerialLink
from virtual_robot import VirtualRobot

from ragno.link import protocol as sp


@pytest.fixture
def robot(tmp_path):
    r = VirtualRobot(tmp_path / "robot.tty").start()
    yield r
    r.stop()


@pytest.fixture
def link(robot):
    lk = SerialLink(str(robot.link))
    lk.open()
    yield lk
    lk.close()


def test_request_response_and_silent_orders(link, robot):
    pong = link.request(sp.Ping(token=0xC0FFEE, seq=link.next_seq()), 1.0)
    assert isinstance(pong, sp.Pong) and pong.token == 0xC0FFEE
    # SET_REFS is answered only when refused: it must never be counted as a timeout.
    link.send(sp.SetRefs(pulses_us=[1500] * 18, modes=[0] * 6, seq=link.next_seq()))
    m = link.request(sp.StateRequest(seq=link.next_seq()), 1.0)
    assert isinstance(m, sp.Measurement) and m.refs_seq == robot.refs_seq
    time.sleep(0.1)
    assert link.expire(0.05) == 0 and link.timeouts == 0 and link.in_flight() == 0
    assert link.rtt_ms(0.5) < 50 and len(link.rtts) == 2


def test_replies_are_matched_through_garbage(link, robot):
    bad = bytearray(sp.encode(sp.Pong(token=7, seq=9)))
    bad[6] ^= 0x01
    for i in range(10):
        robot.inject(b"\xa5\xa5\x5a\x81\x00" + bytes(bad) + b"noise" * i)
        assert isinstance(link.request(sp.Ping(token=i, seq=link.next_seq()), 1.0), sp.Pong)
    c = link.parser.counters()
    assert c["crc_errors"] == 10 and c["garbage_bytes"] > 100 and c["frames_ok"] == 10


def test_silent_robot_times_out(link, robot):
    robot.silent = True
    t0 = time.monotonic()
    assert link.request(sp.Version(seq=link.next_seq()), 0.05) is None
    assert time.monotonic() - t0 < 0.5 and link.timeouts == 1
    link.send(sp.StateRequest(seq=link.next_seq()))
    time.sleep(0.06)
    assert link.expire(0.05) == 1 and link.timeouts == 2
    robot.silent = False
    assert link.request(sp.Version(seq=link.next_seq()), 1.0) is not None


def test_vanishing_device_is_noticed_and_reopened(link, robot):
    robot.disappear()
    assert wait_until(lambda: link.lost, 2)
    with pytest.raises(LinkError):
        link.send(sp.StateRequest(seq=link.next_seq()))
    link.close()
    with pytest.raises(DeviceMissing, match=str(robot.link)):
        link.open()
    robot.reappear()
    link.open()
    assert not link.lost and link.opens == 2
    assert link.request(sp.Ping(token=1, seq=link.next_seq()), 1.0) is not None


def test_missing_device_and_urls(tmp_path):
    with pytest.raises(DeviceMissing, match=r"serial device .*nothing\.tty not found"):
        SerialLink(str(tmp_path / "nothing.tty")).open()
    with pytest.raises(LinkError, match="bogus://x"):
        SerialLink("bogus://x").open()
    # Any pyserial URL: loop:// echoes what we send, and the parser reads our own orders.
    lk = SerialLink("loop://")
    lk.open()
    try:
        lk.send(sp.Version(seq=lk.next_seq()), expect=False)
        assert wait_until(lambda: lk.parser.frames_ok == 1, 2)
    finally:
        lk.close()


def test_bench_link_reaches_the_goal():
    r = subprocess.run(
        [RAGNO, "bench", "link", "--json", "--seconds", "1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["limit_per_s"] == pytest.approx(115200 / 10 / 111)
    assert out["exchanges_per_s"] >= 50  # 5x the paper's 10 frames/s, even when loaded
    assert out["ratio"] >= 0.6  # typically ~1.0 (see docs/bridge.md)
    assert set(out) >= {"exchanges_per_s", "limit_per_s", "ratio"}
