"""Short-step mode: predict a short step ahead, execute exactly it, compare where the robot ends.

`preview` runs the prediction (services/console/predict.py) from the robot's present pose
with the gait's and the sim's parameters and terrain (asked from the running services,
once per run); `send` executes the step the operator previewed (predicted again first if
the robot has moved since), then waits for the robot to stand and reports the predicted
end pose's error against the measured one.

Execution: a walk command with the gait, the step's velocity for `steps` cycles, zero.
Lockstep: all three are sent at once, stamped on the sim's clock (the gait applies each
at its tick), so the step is exact whatever the machine's speed. Real time: the velocity
is repeated at 10 Hz and the zero sent when the sim's clock reaches the end.
"""

from __future__ import annotations

import json
import logging
import math
import multiprocessing
import threading
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

from ragno.services.console import predict
from ragno.services.console.live import GAIT_NAMES
from ragno.services.console.operator import VELOCITY_HZ, Client, CommandError, Operator
from ragno.services.console.predict import (
    LEAD_S,
    Prediction,
    gait_from_params,
    physics_from_params,
)
from ragno.services.console.steps import SETTLE_S, STILL_S, ShortStep, pose_error

from ragno.gait import GaitSettings
from ragno.msgs import GaitCommand, keys
from ragno.scenario import ScenarioError, load_scenario, parse_scenario
from ragno.twin.settings import DEFAULT_SCENARIO

log = logging.getLogger("ragno.console")
REUSE_M, REUSE_RAD = 0.005, math.radians(0.5)  # a preview this close to the pose is reused
WALL_SLACK = 3.0  # real time: a step may take this many times its duration on the wall clock
PARAMS_TIMEOUT = 2.0  # s to wait for the gait's or the sim's parameters
STAND_TIMEOUT = SETTLE_S + 3.0  # sim s after the velocity ends to wait for a stand
# sim s: lockstep commands are stamped this far ahead of the last clock seen, so that they
# reach the gait before their tick although the sim runs ~20x real time (50 ms of wall time)
SCHEDULE_AHEAD = 1.0


def ask_params(session, robot: str, service: str) -> dict | None:
    """A running service's parameters (its queryable), None if it does not answer."""
    deadline = time.monotonic() + PARAMS_TIMEOUT
    while time.monotonic() < deadline:
        for reply in session.get(keys.PARAMS.expr(robot, service), timeout=0.5):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes()).get("params", {})
            return None
    return None


class ShortSteps:
    """The short-step mode of one console; results go out through `publish(dict)`."""

    def __init__(self, operator: Operator, live, session, robot: str, publish: Callable):
        self.op, self.live, self.session, self.robot = operator, live, session, robot
        self.publish = publish  # a message to every page
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None  # the prediction's process
        self.terrain = None  # the scenario the prediction walks on, once known
        self._gait: GaitSettings | None = None
        self.preview: tuple[ShortStep, Prediction] | None = None
        self._cancel = threading.Event()
        self.running = False
        self.results: list[dict] = []  # every executed step's error, for the bench and the page
        self.gait_notes: set[str] = set()  # what the gait did differently while executing
        operator.on_cancel = self._cancel.set

    # ------------------------------------------------------------------ set-up
    def _setup(self) -> tuple[ProcessPoolExecutor, GaitSettings]:
        """The prediction's process on the sim's terrain and the gait's settings (asked once)."""
        if self._pool is None:
            sim = ask_params(self.session, self.robot, "sim") or {}
            scenario, physics = parse_scenario(DEFAULT_SCENARIO, "<flat>"), None
            try:
                if sim.get("scenario"):
                    scenario = load_scenario(sim["scenario"])
                physics = physics_from_params(sim) if sim else None
            except (ScenarioError, OSError, ValueError) as exc:
                log.warning("prediction on flat ground: the sim's scenario: %s", exc)
            self.terrain = scenario
            self._pool = ProcessPoolExecutor(
                max_workers=1,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=predict.init_worker,
                initargs=(scenario, physics),
            )
            log.info("prediction terrain: %s (%s)", scenario.name, scenario.terrain.kind)
        if self._gait is None:
            params = ask_params(self.session, self.robot, "gait")
            self._gait = gait_from_params(params) if params else GaitSettings()
        return self._pool, self._gait

    def warm_up(self) -> None:
        """Ask the sim and the gait for their parameters and start the prediction's process
        (a thread calls this at start: the first preview then waits for neither)."""
        try:
            with self._lock:
                pool, _ = self._setup()
            pool.submit(predict.worker_ready).result()
        except Exception:  # noqa: BLE001 - the first preview tries again and reports it
            log.exception("could not start the prediction's process")

    def world_obstacles(self) -> list:
        """The sim's scenario obstacles (world footprints) for the map, once known."""
        sc = self.terrain
        if sc is None:
            return []
        return [
            [[round(x, 3), round(y, 3)] for x, y in ob.corners()] for ob in sc.terrain.obstacles
        ]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)

    def _pose(self) -> tuple[float, float, float]:
        pose = self.live.pose()
        if pose is None:
            raise CommandError("no pose from the robot yet (truth/pose or state/odometry)")
        return pose

    # ------------------------------------------------------------------ commands
    def predict(self, step: ShortStep) -> Prediction:
        """Run the prediction from the present pose (blocking: seconds) and show it."""
        with self._lock:
            pool, gait = self._setup()
            pred = pool.submit(predict.run_in_worker, step, self._pose(), gait).result()
            self.preview = (step, pred)
        self.publish({"type": "prediction", "step": step.__dict__, "prediction": pred.to_json()})
        log.info(
            "prediction: %s -> x %.3f y %.3f yaw %.1f deg, margin >= %.3f m, %d collision(s), "
            "%.1f s sim in %.2f s",
            step.describe(),
            *pred.end[:2],
            math.degrees(pred.end[2]),
            pred.min_margin,
            len(pred.collisions),
            pred.sim_s,
            pred.wall_s,
        )
        return pred

    def send(self, client: Client, step: ShortStep) -> None:
        """Execute `step` (blocking until the robot stands, or cancelled)."""
        self.op.require(client)
        with self.op._lock:
            if self.op.mode != "idle":
                raise CommandError(f"the robot is busy ({self.op.mode}): stop it first")
            self.op.mode = "step"
        try:
            pred = self._fresh_prediction(step)
            self._cancel.clear()
            self.gait_notes = set()
            self.running = True
            self._execute(step)
            if self._cancel.is_set():
                self.publish({"type": "step_result", "cancelled": True})
                return
            self._compare(step, pred)
        finally:
            self.running = False
            with self.op._lock:
                if self.op.mode == "step":
                    self.op.mode = "idle"

    def _fresh_prediction(self, step: ShortStep) -> Prediction:
        pose = self._pose()
        prev = self.preview
        if prev is not None and prev[0] == step:
            d, dyaw = pose_error(prev[1].start, pose)
            if d <= REUSE_M and abs(dyaw) <= REUSE_RAD:
                return prev[1]
        return self.predict(step)

    def _execute(self, step: ShortStep) -> None:
        _, gait = self._setup()
        pubs, v = self.op.pubs, step.velocity()
        duration = step.duration(gait.updated({"gait": step.gait}, source="short step"))
        t_now = self.live.sim_time()
        if self.live.lockstep() and t_now is not None:
            t0 = t_now + SCHEDULE_AHEAD
            pubs.put_gait(GaitCommand.ACTION_WALK, step.gait, stamp=t0)
            pubs.put_velocity(v, stamp=t0 + LEAD_S)
            pubs.put_velocity((0.0, 0.0, 0.0), stamp=t0 + LEAD_S + duration)
            self.op.walking = True
            t_end = t0 + LEAD_S + duration
        else:
            pubs.put_gait(GaitCommand.ACTION_WALK, step.gait)
            self.op.walking = True
            self._sleep(LEAD_S)
            t_end = self._clock() + duration
            # a sim whose clock stalls must not keep the robot walking
            wall_end = time.monotonic() + WALL_SLACK * duration + 5.0
            while not self._cancel.is_set():
                left = t_end - self._clock()
                if left <= 0:
                    break
                if time.monotonic() > wall_end:
                    pubs.put_velocity((0.0, 0.0, 0.0))
                    raise CommandError(
                        f"the sim's clock did not reach the step's end within "
                        f"{WALL_SLACK * duration + 5.0:.0f} s of wall time: stopped"
                    )
                pubs.put_velocity(v)
                self._watch_gait(step)
                self._sleep(min(left, 1.0 / VELOCITY_HZ))
            pubs.put_velocity((0.0, 0.0, 0.0))
        self._wait_stand(t_end, step)

    def _clock(self) -> float:
        t = self.live.sim_time()
        return time.monotonic() if t is None else t

    def _sleep(self, s: float) -> None:
        self._cancel.wait(max(0.0, s))

    def _wait_stand(self, t_end: float, step: ShortStep) -> None:
        """Until no leg has swung for STILL_S of sim time after t_end (or a timeout)."""
        still_since = None
        wall_limit = time.monotonic() + 60.0  # a sim that stopped must not hang the console
        while not self._cancel.is_set() and time.monotonic() < wall_limit:
            t = self._clock()
            phase = self.live.get("phase")
            swinging = phase is None or any(leg.swing for leg in phase.legs)
            if t >= t_end:
                if swinging:
                    still_since = None
                elif still_since is None:
                    still_since = t
                if (still_since is not None and t - still_since >= STILL_S) or (
                    t - t_end >= STAND_TIMEOUT
                ):
                    return
            self._watch_gait(step)
            self._sleep(0.02)

    def _watch_gait(self, step: ShortStep) -> None:
        """Note what the gait did that the prediction does not model: another gait than
        asked (its caution level), a command clamped by the caution level."""
        phase = self.live.get("phase")
        if phase is None:
            return
        name = GAIT_NAMES.get(phase.gait, "?")
        if name != step.gait:
            self.gait_notes.add(f"walked {name}, not {step.gait}")
        reason = phase.clamp_reason
        if "strategy level" in reason:
            self.gait_notes.add(
                "strategy level" + reason.split("strategy level", 1)[1].split(":")[0]
            )

    def _compare(self, step: ShortStep, pred: Prediction) -> None:
        actual = self._pose()
        dist, dyaw = pose_error(pred.end, actual)
        moved, _ = pose_error(pred.start, actual)
        result = {
            "type": "step_result",
            "step": step.__dict__,
            "predicted": list(pred.end),
            "actual": list(actual),
            "error_m": dist,
            "error_yaw_rad": dyaw,
            "moved_m": moved,
            "lockstep": self.live.lockstep(),
            "gait_notes": sorted(self.gait_notes),
        }
        self.results.append(result)
        self.publish(result)
        text = (
            f"short step {step.describe()}: ended {1000 * dist:.0f} mm, "
            f"{math.degrees(dyaw):+.1f} deg from the prediction"
            + (f" (the gait: {', '.join(sorted(self.gait_notes))})" if self.gait_notes else "")
        )
        self.live.note(text, self.live.sim_time())
        log.info(text)
