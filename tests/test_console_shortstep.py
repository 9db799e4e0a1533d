"""Short-step mode in a real browser on a lockstep stack: the ghost appears, the robot ends there.

Lockstep makes the executed step exact (every command stamped on the sim's clock), so the
prediction's error is the model's alone: the same gait engine and MuJoCo robot, from the
measured pose, against the sim's own noise.
"""

from __future__ import annotations

import math

import pytest
from console_stack import ConsoleStack, browser_missing

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(browser_missing() is not None, reason=str(browser_missing())),
]
END_TOL_M = 0.02  # the robot ends within this of the ghost (lockstep)
END_TOL_YAW = math.radians(3.0)
GHOST_RGB = (204, 136, 255)  # map.js draws the prediction in #c8f
OBSTACLE_RGB = (255, 85, 85)  # and the scenario's obstacles in #f55
# An obstacle the map shows (the robot steps away from it): the prediction walks on the
# sim's own scenario.
SCENARIO = """name: console-test
description: flat, one box off the robot's way
terrain: {kind: flat}
obstacles:
  - {kind: box, x: 0.5, y: -0.45, size_x: 0.1, size_y: 0.2, height: 0.1}
duration: 3600
"""


def _pixels(page, rgb) -> int:
    return page.evaluate(
        """([r, g, b]) => {
        const c = document.getElementById('map');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4)
            if (Math.abs(d[i] - r) < 30 && Math.abs(d[i + 1] - g) < 30
                && Math.abs(d[i + 2] - b) < 30) n++;
        return n;
    }""",
        list(rgb),
    )


def test_short_step_ghost_appears_and_the_robot_ends_within_it(tmp_path):
    scenario = tmp_path / "console-test.yaml"
    scenario.write_text(SCENARIO)
    with ConsoleStack(tmp_path, lockstep=True, camera=False, scenario=scenario) as st:
        page = st.page()
        page.wait_for_function(
            "window.__console.state && window.__console.state.world_obstacles.length === 1",
            timeout=20000,
        )
        page.wait_for_timeout(300)
        assert _pixels(page, OBSTACLE_RGB) > 30
        page.click("#take")
        page.click("#dirs button[data-dir='forward-left']")
        page.fill("#steps", "2")
        page.select_option("#gait", "tripod")
        assert _pixels(page, GHOST_RGB) == 0
        page.click("#preview")
        page.wait_for_function(
            "window.__console.prediction !== null || window.__console.errors.length", timeout=60000
        )
        assert page.evaluate("window.__console.errors") == []
        pred = page.evaluate("window.__console.prediction.prediction")
        page.wait_for_timeout(300)  # a state update redraws the map with the ghost
        assert _pixels(page, GHOST_RGB) > 30
        start = st.pose()
        moved = math.hypot(pred["end"][0] - start[0], pred["end"][1] - start[1])
        assert moved > 0.1, pred  # 2 tripod cycles at 0.12 m/s, slantwise
        assert pred["min_margin"] > 0.005 and pred["collisions"] == [] and not pred["fell"]
        assert "no leg collision" in page.inner_text("#prediction")
        page.click("#send")
        page.wait_for_function(
            "window.__console.results.length || window.__console.errors.length", timeout=90000
        )
        assert page.evaluate("window.__console.errors") == []
        res = page.evaluate("window.__console.results[0]")
        end = st.pose()
        assert math.hypot(end[0] - res["actual"][0], end[1] - res["actual"][1]) < 0.003
        assert res["error_m"] < END_TOL_M, (res, st.log("console")[-2000:])
        assert abs(res["error_yaw_rad"]) < END_TOL_YAW, res
        assert "from the prediction" in page.inner_text("#result")
        assert "prediction terrain: console-test" in st.log("console")
        assert page.errors == [], page.errors
