"""The robot's sensors: 10-bit pots, foot switches, 2-axis accelerometer, yaw gyro, camera."""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass

import numpy as np

from ragno.robot import kinematics
from ragno.runtime import priority

GRAVITY = 9.81
# Lockstep waits this long at most for the renderer to take a frame: a stuck renderer
# costs frames, never the run.
FRAME_WAIT_S = 10.0
CAMERA_STOP_WAIT_S = 5.0
# The camera's start (importing OpenCV, the GL context, the first frame) holds the GIL for
# up to a second on a loaded host; waited for before the physics steps (see Camera)
CAMERA_START_WAIT_S = 30.0
log = logging.getLogger("ragno.sim")


@dataclass(frozen=True)
class SensorParams:
    noise: bool = True
    adc_bits: int = 10
    pot_noise_lsb: float = 0.5  # potentiometer + ADC noise, in ADC counts (1 sigma)
    switch_close_n: float = 1.0  # foot switch closes above this normal force
    switch_open_n: float = 0.6  # ... and opens again below this one (hysteresis)
    accel_noise: float = 0.03  # m/s², 1 sigma per reading
    gyro_noise: float = 0.003  # rad/s
    gyro_bias: float = 0.005  # rad/s, a constant offset (the paper integrates it)


class Potentiometers:
    """Joint angles as the leg controllers read them: quantised over the servo range."""

    def __init__(self, p: SensorParams, rng: np.random.Generator):
        lim = kinematics.JOINT_LIMITS_18
        self.lo, span = lim[:, 0], lim[:, 1] - lim[:, 0]
        self.full = 2**p.adc_bits - 1
        self.lsb = span / self.full
        self.sigma = p.pot_noise_lsb if p.noise else 0.0
        self.rng = rng

    def read(self, q: np.ndarray) -> np.ndarray:
        counts = (q - self.lo) / self.lsb
        if self.sigma:
            counts = counts + self.rng.normal(0.0, self.sigma, counts.shape)
        counts = np.clip(np.rint(counts), 0, self.full)
        return self.lo + counts * self.lsb


class FootSwitches:
    """Micro-switches: closed above a force threshold, open below a lower one."""

    def __init__(self, p: SensorParams):
        self.close_n, self.open_n = p.switch_close_n, p.switch_open_n
        self.closed = np.zeros(6, dtype=bool)

    def update(self, force: np.ndarray) -> np.ndarray:
        """New states from the feet's normal forces; returns the legs that just closed."""
        was = self.closed
        now = np.where(was, force > self.open_n, force > self.close_n)
        self.closed = now
        return now & ~was


class Inclinometer:
    """Dual-axis accelerometer (body x, y) and yaw-rate gyro, averaged over a control period.

    The accelerometer reads specific force (gravity's reaction plus the body's own
    acceleration); roll and pitch are inferred from it as a 2-axis inclinometer does:
    pitch = asin(-ax/g), roll = asin(ay/(g·cos pitch)).
    """

    def __init__(self, p: SensorParams, rng: np.random.Generator):
        self.p, self.rng = p, rng

    def read(self, accel_mean: np.ndarray, gyro_z_mean: float) -> tuple[float, ...]:
        ax, ay = float(accel_mean[0]), float(accel_mean[1])
        gz = float(gyro_z_mean) + self.p.gyro_bias
        if self.p.noise:
            ax += self.rng.normal(0.0, self.p.accel_noise)
            ay += self.rng.normal(0.0, self.p.accel_noise)
            gz += self.rng.normal(0.0, self.p.gyro_noise)
        pitch = math.asin(max(-1.0, min(1.0, -ax / GRAVITY)))
        roll = math.asin(max(-1.0, min(1.0, ay / (GRAVITY * max(math.cos(pitch), 1e-6)))))
        return ax, ay, gz, roll, pitch


class Camera:
    """Offscreen front camera, rendered and JPEG-encoded in its own thread.

    The physics thread hands over a copy of qpos and the sim time (`offer`); the worker
    renders it with its own MjData and GL context, so rendering never touches the
    physics state. In real time a slow frame is dropped rather than slowing the sim
    down; in lockstep none is (the sim waits), so a run's frames do not depend on the
    machine.
    `on_frame(jpeg_bytes, sim_time)` is called from the worker thread.

    The constructor returns once the worker has rendered and encoded a first frame: its
    start holds the GIL for long stretches (importing OpenCV, building the GL context),
    and beside a running physics loop that stalled the robot for 0.5 s or more a second
    after a real-time start, which the gait read as a lost robot.
    """

    def __init__(
        self, model, width: int, height: int, quality: int, on_frame, camera: str = "front"
    ):
        self.model, self.width, self.height, self.quality = model, width, height, quality
        self.on_frame, self.camera = on_frame, camera
        self._slot: tuple[np.ndarray, float] | None = None
        self._cv = threading.Condition()
        self._stop = False
        self.frames = 0
        self.dropped = 0
        self.error: str | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-camera", daemon=True)
        self._thread.start()
        if not self._ready.wait(CAMERA_START_WAIT_S):
            log.warning("the camera took over %.0f s to start: going on", CAMERA_START_WAIT_S)

    def offer(self, qpos: np.ndarray, sim_time: float, wait: bool = False) -> None:
        """A frame to render. `wait` (lockstep): wait until the previous offer has been
        taken rather than drop it, so every offered frame goes out, however slow."""
        with self._cv:
            if wait:
                self._cv.wait_for(
                    lambda: (
                        self._slot is None
                        or self._stop
                        or self.error is not None
                        or not self._thread.is_alive()
                    ),
                    timeout=FRAME_WAIT_S,
                )
            if self._slot is not None:
                self.dropped += 1
            self._slot = (qpos.copy(), sim_time)
            self._cv.notify_all()

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(timeout=CAMERA_STOP_WAIT_S)

    def _run(self) -> None:
        try:
            self._work()
        finally:
            self._ready.set()  # also when it failed: the sim goes on without frames

    def _work(self) -> None:
        import cv2
        import mujoco

        # a sensor, not the robot: out of the physics' real-time class (the renderer's
        # own threads start from this one and inherit it)
        priority.ordinary_thread()
        try:
            renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
        except Exception as exc:  # noqa: BLE001 - no GL: the sim goes on without a camera
            self.error = f"camera disabled: cannot render offscreen ({exc}); set MUJOCO_GL=egl"
            log.error(self.error)
            return
        data = mujoco.MjData(self.model)
        params = [int(cv2.IMWRITE_JPEG_QUALITY), int(self.quality)]
        try:
            self._render(renderer, data, self.model.qpos0, params)  # warm-up, not sent
            self._ready.set()
            while True:
                with self._cv:
                    while self._slot is None and not self._stop:
                        self._cv.wait()
                    if self._stop:
                        return
                    qpos, t = self._slot
                    self._slot = None
                    self._cv.notify_all()  # a waiting offer may go on
                jpg = self._render(renderer, data, qpos, params)
                if jpg is not None:
                    self.frames += 1
                    self.on_frame(jpg, t)
        except Exception:  # noqa: BLE001
            log.exception("camera thread failed")
        finally:
            renderer.close()

    def _render(self, renderer, data, qpos, params) -> bytes | None:
        """One frame of the pose `qpos`, JPEG-encoded (None: the encoder refused it)."""
        import cv2
        import mujoco

        data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)
        renderer.update_scene(data, camera=self.camera)
        rgb = renderer.render()
        ok, jpg = cv2.imencode(".jpg", rgb[:, :, ::-1], params)
        return jpg.tobytes() if ok else None
