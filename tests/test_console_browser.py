"""The console in a real browser on a real-time stack: page, camera, keys, lease, e-stop.

One stack (sim with its camera, gait, console; real time) for the module; Chromium (the
Debian package) driven by Playwright, no browser download.
"""

from __future__ import annotations

import json
import math
import time

import pytest
from console_stack import ConsoleStack, browser_missing

from ragno.msgs import GaitCommand

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(browser_missing() is not None, reason=str(browser_missing())),
]
RELEASE_STOP_S = 0.2  # the bound: releasing stops the robot within this
RELEASE_WORST_S = 0.5  # one release of three may be late on a loaded 2-core machine
STILL_M = 0.006  # m the body may move in a second once stopped and settled
STOPPED_M = 0.008  # m the body moves in 0.35 s once stopped (0.3-7.7 mm; walking: ~33)


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    with ConsoleStack(tmp_path_factory.mktemp("console"), lockstep=False, camera=True) as st:
        yield st


@pytest.fixture(scope="module")
def page(stack):
    return stack.page()


@pytest.fixture(autouse=True)
def _keys_released(page):
    """A test that fails with W held must not leave the next one a walking robot."""
    yield
    page.keyboard.up("w")
    page.evaluate("window.dispatchEvent(new Event('blur'))")  # the page stops driving


MINE = (
    "window.__console.state && window.__console.state.operator.holder"
    " && window.__console.state.operator.holder.id === window.__console.me.id"
)


def _take(page) -> None:
    """Hold the lease (take it if this page does not yet)."""
    page.wait_for_function("window.__console.state !== null", timeout=15000)
    if not page.evaluate(MINE):
        page.click("#take")
    page.wait_for_function(MINE, timeout=15000)


def _moved(stack, seconds: float) -> float:
    a = stack.pose()
    time.sleep(seconds)
    b = stack.pose()
    return math.hypot(b[0] - a[0], b[1] - a[1])


def test_page_loads_without_console_errors_and_shows_the_robot(stack, page):
    page.wait_for_function("window.__console.state && window.__console.state.pose", timeout=10000)
    state = page.evaluate("window.__console.state")
    assert set(state["services"]) >= {"sim", "gait", "console"}, state["services"]
    assert all(s["alive"] for s in state["services"].values()), state["services"]
    assert len(state["feet"]) == 6 and len(state["support"]) >= 3, state
    assert state["robot"]["watchdog"] in (True, False) and state["robot"]["current_a"] > 0
    assert page.inner_text("#lease").startswith("lease: free")
    assert page.errors == [], page.errors


def test_camera_image_updates(stack, page):
    page.wait_for_function("window.__console.frames.length >= 3", timeout=15000)
    first = page.evaluate("window.__console.frames[window.__console.frames.length - 1]")
    src1 = page.get_attribute("#camera", "src")
    page.wait_for_function(
        f"window.__console.frames.some(f => f.n > {first['n']} + 3)", timeout=30000
    )
    assert page.get_attribute("#camera", "src") != src1
    size = page.evaluate(
        "(i => [i.naturalWidth, i.naturalHeight])(document.getElementById('camera'))"
    )
    assert size == [160, 120], size
    assert page.errors == [], page.errors


def test_a_second_page_sees_the_lease_and_cannot_drive(stack, page):
    _take(page)
    other = stack.page()
    other.wait_for_function(
        "window.__console.state && window.__console.state.operator.holder", timeout=15000
    )
    assert other.inner_text("#lease").startswith("driving: operator")
    assert other.is_disabled("#take")
    n = len(stack.velocities)
    other.evaluate(
        "window.__console.ws.send(JSON.stringify({type: 'drive', vx: 0.1, vy: 0, wz: 0}))"
    )
    other.wait_for_function("window.__console.errors.length > 0", timeout=15000)
    assert "take the controls first" in other.evaluate("window.__console.errors[0]")
    time.sleep(0.3)
    assert all(v[1] == 0 for v in stack.velocities[n:]), stack.velocities[n:]
    other.close()
    stack.pages.remove(other)


def _zero(vx: float, vy: float, wz: float) -> bool:
    return vx == 0 and vy == 0 and wz == 0


def test_key_press_walks_the_robot_and_release_stops_it(stack, page):
    """Three presses: each walks the robot; each release sends the zero command within
    0.2 s (the median; every one within RELEASE_WORST_S on a loaded machine) and the body
    stands still from 0.2 s after that command."""
    _take(page)
    lags, stops = [], []
    for hold in (2.5, 1.2, 1.2):
        x0 = stack.pose()
        page.keyboard.down("w")
        time.sleep(hold)
        x1 = stack.pose()
        # 0.6 of 0.16 m/s forward less the acceleration ramp; a loaded machine's late
        # ticks can make the gait cautious (ripple), so "walks" is a third of that
        dx = (x1[0] - x0[0]) * math.cos(x0[2]) + (x1[1] - x0[1]) * math.sin(x0[2])
        assert dx > 0.025 * hold, (x0, x1, stack.log("gait")[-2000:])
        t_up = time.monotonic()
        page.keyboard.up("w")
        assert stack.wait(lambda t=t_up: stack.first_velocity(t, _zero) is not None, 10)
        t_zero = stack.first_velocity(t_up, _zero)
        lags.append(t_zero - t_up)
        time.sleep(2.0)  # stopped, then the feet stepped home
        # the body stood still from 0.2 s after the zero command (walking: ~20 mm per
        # 0.2 s), until the feet are stepped home (HOME_AFTER_S, 0.6 s)
        stops.append(stack.moved_between(t_zero + RELEASE_STOP_S, t_zero + 0.55))
    why = f"release -> zero command {lags} s, moved after {stops} m"
    assert sorted(lags)[1] < RELEASE_STOP_S and max(lags) < RELEASE_WORST_S, why
    assert sorted(stops)[1] < STOPPED_M and max(stops) < 2 * STOPPED_M, why
    assert _moved(stack, 0.5) < STOPPED_M
    assert page.errors == [], page.errors


def test_a_silent_page_is_stopped_by_the_dead_man(stack, page):
    """A page that sends one drive command and then nothing (frozen, or its link lost)."""
    _take(page)
    t0 = time.monotonic()
    page.evaluate(
        "window.__console.ws.send(JSON.stringify({type: 'drive', vx: 0.1, vy: 0, wz: 0}))"
    )
    assert stack.wait(lambda: stack.first_velocity(t0, lambda vx, vy, wz: vx > 0) is not None, 10)
    t_go = stack.first_velocity(t0, lambda vx, vy, wz: vx > 0)
    assert stack.wait(
        lambda: stack.first_velocity(t_go, lambda vx, vy, wz: vx == 0) is not None, 10
    )
    stopped = stack.first_velocity(t_go, lambda vx, vy, wz: vx == 0) - t_go
    # deadman_s 0.4 by default, the loop at 50 Hz; a loaded machine adds its latency
    assert 0.3 < stopped < 1.0, stopped
    page.wait_for_function(
        "window.__console.state.events.some(e => e.detail.startsWith('dead-man'))", timeout=15000
    )


def test_closing_the_drivers_page_stops_the_robot(stack, page):
    page.click("#release")
    page.wait_for_function("window.__console.state.operator.holder === null", timeout=10000)
    driver = stack.page()
    _take(driver)
    driver.keyboard.down("w")
    assert stack.wait(lambda: any(v[1] > 0 for v in stack.velocities[-3:]), 10)
    t_close = time.monotonic()
    driver.close()
    stack.pages.remove(driver)
    assert stack.wait(
        lambda: stack.first_velocity(t_close, lambda vx, vy, wz: vx == 0) is not None, 10
    )
    assert stack.first_velocity(t_close, lambda vx, vy, wz: vx == 0) - t_close < 1.0


def test_emergency_stop_stops_a_walking_robot(stack, page):
    _take(page)
    page.keyboard.down("w")
    time.sleep(1.5)
    assert _moved(stack, 0.5) > 0.012  # walking (0.6 x 0.16 m/s: ~45 mm in 0.5 s)
    t_stop = time.monotonic()
    page.click("#estop")
    page.keyboard.up("w")
    assert stack.wait(
        lambda: any(t >= t_stop and a == GaitCommand.ACTION_STOP for t, a in stack.gaits), 10
    )
    assert stack.first_velocity(t_stop, lambda vx, vy, wz: vx == 0) is not None
    time.sleep(1.0)  # swing feet put down (0.2 s), the body stopped
    assert _moved(stack, 1.0) < STILL_M
    page.wait_for_function("window.__console.state.operator.estop === true", timeout=10000)
    assert page.is_visible("#resume")
    # while the e-stop is on, driving is refused
    n_err = page.evaluate("window.__console.errors.length")
    page.keyboard.down("w")
    page.wait_for_function(f"window.__console.errors.length > {n_err}", timeout=10000)
    page.keyboard.up("w")
    assert "emergency stop" in page.evaluate(
        "window.__console.errors[window.__console.errors.length - 1]"
    )
    page.click("#resume")
    page.wait_for_function("window.__console.state.operator.estop === false", timeout=10000)
    assert [e for e in page.errors if "emergency" not in e] == [], page.errors


def test_bad_commands_get_clear_errors(stack, page):
    replies = page.evaluate(
        """async () => {
        const out = [];
        const ws = new WebSocket(`ws://${location.host}/ws`);
        await new Promise(r => ws.onopen = r);
        // camera frames (binary) are not replies
        const next = () => new Promise(r => ws.onmessage = ev => {
            if (typeof ev.data === 'string') r(JSON.parse(ev.data));
        });
        await next();  // hello
        const step = '{"direction": "up", "steps": 2, "gait": "tripod"}';
        for (const m of ['not json', '{"type": "fly"}', '{"type": "drive", "vx": 9}',
                         `{"type": "preview", "step": ${step}}`,
                         '{"type": "path", "waypoints": [[1, "x"]]}']) {
            ws.send(m);
            let r = await next();
            while (r.type === 'state') r = await next();
            out.push(r);
        }
        ws.close();
        return out;
    }"""
    )
    errors = [r.get("error", "") for r in replies]
    assert all(r["type"] == "error" for r in replies), replies
    assert "not JSON" in errors[0]
    assert "unknown command 'fly'" in errors[1]
    assert "take the controls first" in errors[2] or "vx 9" in errors[2]
    assert "direction 'up'" in errors[3]
    assert "waypoint" in errors[4]
    assert json.loads(json.dumps(replies))


def test_path_mode_sends_the_clicked_waypoints_to_the_planner(stack, page):
    _take(page)
    page.click(".tabs button[data-mode='path']")
    box = page.locator("#map").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.click(cx + 100, cy)  # ahead of the robot (the map follows it, +x right)
    page.mouse.click(cx + 100, cy - 60)  # and to its left (+y up)
    assert page.evaluate("window.__console.waypoints.length") == 2
    n = len(stack.paths)
    page.click("#sendpath")
    assert stack.wait(lambda: len(stack.paths) > n, 10)
    sent = stack.paths[n]
    here = stack.pose()
    assert len(sent) == 2 and sent[0][0] > here[0] + 0.2 and sent[1][1] > sent[0][1] + 0.1, sent
    page.wait_for_function("document.getElementById('pathinfo').textContent.includes('goal')")
    page.click("#stoppath")
    assert stack.wait(lambda: stack.paths[-1] == [], 10)  # the planner stops following
    page.click(".tabs button[data-mode='step']")
    assert page.errors == [], page.errors
