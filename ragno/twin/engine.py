"""The simulated robot without I/O: physics, servos, sensors, firmware behaviour, tick by tick."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from operator import le

import mujoco
import numpy as np

from ragno.msgs import BodyPose, Clock, FootContacts, Imu, JointCommand, JointState, LegMode
from ragno.robot import kinematics
from ragno.scenario import Scenario
from ragno.twin import state, substeps
from ragno.twin.model import SimModel, build_model, place_standing
from ragno.twin.sensors import FootSwitches, Inclinometer, Potentiometers, SensorParams
from ragno.twin.servos import HS645MG, ServoBank, ServoParams

N_LEGS, N_JOINTS = 6, 18
_MODES = (LegMode.LEG_MODE_STANCE, LegMode.LEG_MODE_SWING, LegMode.LEG_MODE_RELEASE)
# Plain ints and arrays for the per-command checks (the protobuf enum wrapper's attribute
# lookups are Python code).
_STANCE, _SWING, _RELEASE = (int(mo) for mo in _MODES)
_MODE_SET = frozenset(_MODES)
# Sim times are sums of float steps, and limits go through float conversions: comparisons
# allow this much.
EPS = 1e-9
_LO = kinematics.JOINT_LIMITS_18[:, 0] - EPS
_HI = kinematics.JOINT_LIMITS_18[:, 1] + EPS
# The same limits as Python floats: a command's 18 values are checked in C loops over a
# list (numpy's calls on 18 values, right after the physics has taken the caches, cost
# several times more)
_LO_LIST, _HI_LIST = _LO.tolist(), _HI.tolist()
_BADQACC, _BADQVEL, _BADQPOS = (
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
)


@dataclass(frozen=True)
class EngineParams:
    timestep: float = 0.002
    control_rate: float = 50.0
    watchdog_s: float = 0.25  # sim time without a valid command before holding
    settle_s: float = 0.5  # physics before t = 0, so t = 0 is a settled stance
    seed: int = 0
    solver_iterations: int = 50
    servo: ServoParams = HS645MG
    sensors: SensorParams = field(default_factory=SensorParams)
    offscreen: tuple[int, int] = (640, 480)


class SimEngine:
    """Ragno on a scenario's terrain. `apply(cmd)`, then `step()` one control period.

    Firmware behaviour reproduced here (docs/design.md §5):
      * servo limits: a command outside JOINT_LIMITS, non-finite, of the wrong length
        or with an unknown leg mode is rejected and counted, never applied;
      * command watchdog (sim time): once commands have started, if none arrives for
        `watchdog_s` the servos hold the present pose (targets pulled to within the
        loaded-servo error of the measured angles), `watchdog_tripped` is set
        until the next valid command (before the first command the start pose is held,
        and the flag is also set);
      * foot-switch block: a leg in LEG_MODE_SWING whose switch closes is frozen at
        once (checked every physics step) at its measured angles and reported in
        `blocked` until a command gives it LEG_MODE_RELEASE.
    """

    def __init__(self, scenario: Scenario, params: EngineParams | None = None):
        self.p = p = params or EngineParams()
        self.scenario = scenario
        self.sm: SimModel = build_model(
            scenario.terrain, p.timestep, p.servo, scenario.start, p.offscreen, p.solver_iterations
        )
        self.m = self.sm.model
        self.d = mujoco.MjData(self.m)
        self.period = 1.0 / p.control_rate
        self.substeps = max(1, int(round(self.period / p.timestep)))
        if abs(self.substeps * p.timestep - self.period) > EPS:
            raise ValueError(
                f"the control period {self.period * 1000:g} ms is not a whole "
                f"number of physics steps of {p.timestep * 1000:g} ms"
            )
        rng = np.random.default_rng(p.seed or scenario.seed)
        self.servos = ServoBank(p.servo)
        self.pots = Potentiometers(p.sensors, rng)
        self.switches = FootSwitches(p.sensors)
        self.imu = Inclinometer(p.sensors, rng)
        # Servo pulses come every refresh period (rounded to whole physics steps).
        self._refresh_substeps = max(1, int(round(1.0 / (p.servo.refresh_hz * p.timestep))))
        # Views into MjData (slices are views, so no copies in the hot loop).
        self._q = self.d.qpos[self.sm.joint_qpos]
        self._touch = self.d.sensordata[self.sm.touch]
        self._imu = self.d.sensordata[self.sm.imu]
        # The compiled substep loop's constants: MuJoCo's pointers, the drive law
        self._ptrs = (self.m._address, self.d._address)
        xp, fp = self.servos.drive_law
        self._law = (xp, fp, substeps.interp_slopes(xp, fp))
        self._no_watch = np.full(N_LEGS, np.inf)
        self._warnings = self.d.warning.number  # a view: MuJoCo's counts as they change
        self.reset()

    # ----------------------------------------------------------------------- state
    def reset(self) -> None:
        p = self.p
        q0 = kinematics.standing_joints()
        place_standing(self.sm, self.d, self.scenario.start, q0)
        self.servos.set_all(q0)
        self.servos.enabled = True
        self._limp = np.zeros(N_JOINTS, dtype=bool)  # set_servo_targets: no pulses
        self._some_limp = False
        self.mode = np.zeros(N_LEGS, dtype=int)
        self.blocked = np.zeros(N_LEGS, dtype=bool)
        self.commands_applied = 0
        self.commands_rejected = 0
        self.instabilities = 0
        self.command_seq = 0
        self.last_command_time: float | None = None
        self.watchdog_tripped = True
        self.tick = 1
        # Settle: the robot is dropped from 1 mm and loads its servos, then time starts.
        for _ in range(int(round(p.settle_s / p.timestep))):
            self.servos.drive(self._q, self.d.ctrl)
            mujoco.mj_step(self.m, self.d)
        self.switches.update(self._touch)
        self.d.time = 0.0
        self._since_refresh = self._refresh_substeps  # the first substep is a refresh
        self._prev_meas = self.pots.read(self._q)
        self._meas = self._prev_meas.copy()
        self._drive_sum = np.zeros(N_JOINTS)
        self._imu_sum = np.zeros(6)
        self._q_start = self._q.copy()
        # The settled stance's holding torque: the first tick reports the loaded current.
        self._drive_mean = np.array(self.d.ctrl[:N_JOINTS])
        self._imu_mean = np.array(self._imu)
        self._velocity = np.zeros(N_JOINTS)
        self._meas_velocity = np.zeros(N_JOINTS)
        self._net = self._net_torque()
        self._current = self.servos.supply_current(self._net, self._velocity)
        self._imu_reading = self.imu.read(self._imu_mean[:3], self._imu_mean[5])

    @property
    def time(self) -> float:
        return float(self.d.time)

    def joint_angles(self) -> np.ndarray:
        """True joint angles (18), leg-major."""
        return self._q.copy()

    def feet_world(self) -> np.ndarray:
        return self.d.site_xpos[self.sm.foot_sites].copy()

    def body_pose(self) -> np.ndarray:
        """(x, y, z, roll, pitch, yaw) of the body in the world (ground truth)."""
        rpy = kinematics.matrix_rpy(self.d.xmat[self.sm.torso].reshape(3, 3))
        return np.concatenate([self.d.qpos[0:3], rpy])

    # -------------------------------------------------------------------- commands
    def _check(self, cmd: JointCommand) -> tuple[str | None, np.ndarray | None]:
        """(why `cmd` cannot be applied, or None; its positions as an array when it has
        any). The Node's codec checks most of this already; the sim checks again because
        nothing invalid may reach a servo. Runs for every command: no per-element Python
        loops, limits precomputed."""
        modes = cmd.mode
        if len(modes) not in (0, N_LEGS):
            return f"mode has {len(modes)} values, expected {N_LEGS}", None
        if modes and not _MODE_SET.issuperset(modes):
            return f"unknown leg mode in {list(modes)}", None
        n = len(cmd.position)
        if (cmd.hold or cmd.relax) and n == 0:
            return None, None
        if n != N_JOINTS:
            return f"position has {n} values, expected {N_JOINTS}", None
        position = cmd.position[:]
        if not all(map(math.isfinite, position)):
            return "position is not finite", None
        if not (all(map(le, _LO_LIST, position)) and all(map(le, position, _HI_LIST))):
            i = next(i for i, v in enumerate(position) if not _LO_LIST[i] <= v <= _HI_LIST[i])
            return f"position[{i}] = {position[i]:.4f} rad is outside the servo range", None
        return None, np.array(position, dtype=float)

    def apply(self, cmd: JointCommand) -> str | None:
        """Apply a command now (the next refresh pulse carries it); returns a rejection."""
        why, q = self._check(cmd)
        if why is not None:
            self.commands_rejected += 1
            return why
        if len(cmd.mode):
            modes = np.array(cmd.mode[:], dtype=int)
            release = modes == _RELEASE
            if release.any():
                self.blocked[release] = False
                modes[release] = _STANCE
            self.mode[:] = modes
        else:
            self.mode[:] = _STANCE
        self.servos.enabled = not cmd.relax
        self._limp[:] = False
        self._some_limp = False
        if cmd.hold:
            target = self._q.copy()
        elif q is not None:
            target = q
        else:
            target = self.servos.commanded.copy()
        # A blocked leg keeps its frozen targets whatever the command says.
        if self.blocked.any():
            keep = np.repeat(self.blocked, 3)
            self.servos.commanded[:] = np.where(keep, self.servos.commanded, target)
        else:
            self.servos.commanded[:] = target
        self.commands_applied += 1
        self.command_seq = cmd.header.seq
        self.last_command_time = self.time
        self.watchdog_tripped = False
        return None

    def set_servo_targets(self, q, enabled) -> None:
        """External servo control (a leg controller outside the sim: the HIL firmware's pulses).

        `q`: 18 target angles (rad), what each servo's last pulse asked for (nan: keep the
        present target, e.g. the start pose of a servo that never had a pulse); `enabled`:
        18 bools, False = no pulses on that servo (it goes limp: no drive torque, only its
        back-EMF damping). Taken at once (the pulse was measured, the servo has it) and
        kept until the next call; `apply()` is for the stack's JointCommands instead and
        its models (command watchdog, foot-switch block) stay idle while only this is used.
        """
        q = np.asarray(q, dtype=float)
        on = np.asarray(enabled, dtype=bool)
        if q.shape != (N_JOINTS,) or on.shape != (N_JOINTS,):
            raise ValueError(f"servo targets need {N_JOINTS} angles and {N_JOINTS} enables")
        if np.isinf(q).any():
            raise ValueError("servo targets are not finite")
        s = self.servos
        q = np.where(on & ~np.isnan(q), q, s.commanded)
        s.commanded[:] = q
        s.latched[:] = q
        s.enabled = bool(on.any())
        np.logical_not(on, out=self._limp)
        self._some_limp = bool(s.enabled and self._limp.any())

    def _watchdog(self) -> None:
        if self.last_command_time is None:
            return
        if (
            not self.watchdog_tripped
            and self.time - self.last_command_time >= self.p.watchdog_s - EPS
        ):
            self.watchdog_tripped = True
            # Hold where the legs are: a joint still travelling to a far target stops,
            # but a loaded joint keeps the error that makes its holding torque (setting
            # the target to the measured angle would let every loaded joint sag by it).
            band = self.p.servo.saturation_error + self.p.servo.deadband_rad
            q = self._q
            self.servos.set_all(q + np.clip(self.servos.latched - q, -band, band))

    # ------------------------------------------------------------------------ step
    def step(self) -> None:
        """Advance one control period (substeps of physics with the servo loops)."""
        self._watchdog()
        m, d, servos = self.m, self.d, self.servos
        q, touch, imu, ctrl = self._q, self._touch, self._imu, d.ctrl
        drive, mj_step = servos.drive, mujoco.mj_step
        drive_sum, imu_sum = self._drive_sum, self._imu_sum
        drive_sum[:] = 0.0
        imu_sum[:] = 0.0
        self._q_start[:] = q
        # Swing legs whose switch has opened since they lifted are watched every physics
        # step: their threshold is the closing force, every other leg's is infinite.
        swing = (self.mode == _SWING) & ~self.blocked
        armed = swing & ~self.switches.closed
        watch = bool(armed.any())
        if watch:
            thr = np.where(armed, self.switches.close_n, np.inf)
        refresh, since = self._refresh_substeps, self._since_refresh
        t_end = d.time + self.substeps * self.p.timestep
        bad_before = self._divergences()
        if substeps.ready:
            since = self._compiled_substeps(since, watch, thr if watch else self._no_watch)
        else:
            for _ in range(self.substeps):
                if since >= refresh:
                    servos.latch()
                    since = 0
                since += 1
                drive(q, ctrl)
                if self._some_limp:
                    ctrl[self._limp] = 0.0
                drive_sum += ctrl
                mj_step(m, d)
                imu_sum += imu
                if watch and (touch > thr).any():
                    watch = self._watched_closed(thr)
        self._since_refresh = since
        if self._divergences() != bad_before:
            # MuJoCo reset the state (and its clock) after a divergence: keep sim time
            # monotonic for every stamp, and let the service report it.
            self.instabilities += 1
            d.time = t_end
        self.switches.update(touch)
        n = self.substeps
        np.divide(drive_sum, n, out=self._drive_mean)
        np.divide(imu_sum, n, out=self._imu_mean)
        self._velocity = (q - self._q_start) / self.period
        self.tick += 1
        self._prev_meas = self._meas
        self._meas = self.pots.read(q)
        self._meas_velocity = (self._meas - self._prev_meas) / self.period
        self._net = self._net_torque()
        self._current = self.servos.supply_current(self._net, self._velocity)
        # Sensor noise is drawn once a tick, here, never when publishing: a republished
        # tick (lockstep) must not shift the random stream, or runs would differ.
        self._imu_reading = self.imu.read(self._imu_mean[:3], self._imu_mean[5])
        self._watchdog()  # so the state of this tick shows a trip

    def _compiled_substeps(self, since: int, watch: bool, thr: np.ndarray) -> int:
        """The tick's physics steps in the compiled loop (ragno/twin/substeps.py: the
        Python loop's bits), stopping for a watched switch that closed; the new `since`."""
        s, left = self.servos, self.substeps
        while left:
            done, since, closed = substeps.run(
                self._ptrs[0],
                self._ptrs[1],
                left,
                self._refresh_substeps,
                since,
                s.commanded,
                s.latched,
                s.enabled,
                self._limp,
                self._some_limp,
                self._q,
                self.d.ctrl,
                *self._law,
                self._drive_sum,
                self._imu_sum,
                self._imu,
                self._touch,
                thr,
                watch,
            )
            left -= done
            if closed:
                watch = self._watched_closed(thr)
        return since

    def _watched_closed(self, thr: np.ndarray) -> bool:
        """Block the legs whose watched switch closed (their force above `thr`, which then
        stops watching them); whether any leg is still watched."""
        hit = self._touch > thr
        self._block(hit)
        thr[hit] = np.inf
        return bool(np.isfinite(thr).any())

    def _divergences(self) -> int:
        w = self._warnings
        return int(w[_BADQACC]) + int(w[_BADQVEL]) + int(w[_BADQPOS])

    def _block(self, legs: np.ndarray) -> None:
        for leg in np.flatnonzero(legs):
            self.blocked[leg] = True
            sl = slice(3 * leg, 3 * leg + 3)
            self.servos.commanded[sl] = self._q[sl]
            self.servos.latched[sl] = self._q[sl]

    # -------------------------------------------------------------------- messages
    def _net_torque(self) -> np.ndarray:
        if not self.servos.enabled:
            return -self.p.servo.damping * self._velocity
        return self.servos.net_torque(self._drive_mean, self._velocity)

    def supply_current(self) -> float:
        """Estimated battery current over the last period, A (servos.py has the model)."""
        return self._current

    # The tick's messages, the very bytes the sim publishes (ragno/twin/state.py builds
    # them from the state vector, as the service does), each built alone.
    def _vector(self, lockstep: bool = False, rtf: float = 0.0, inputs: int = 0) -> np.ndarray:
        return state.fill(self, np.empty(state.SIZE), lockstep, rtf, inputs)

    def state_payloads(
        self,
        head: bytes | None = None,
        rejected_elsewhere: int = 0,
        lockstep: bool = False,
        rtf: float = 0.0,
        inputs: int = 0,
    ) -> tuple:
        """(state/joints, state/contacts, state/imu, truth/pose, sim/clock) payloads."""
        return state.payloads(self._vector(lockstep, rtf, inputs), head, rejected_elsewhere)

    def joint_state_msg(self, rejected_elsewhere: int = 0) -> JointState:
        return JointState.FromString(state.joints(self._vector(), b"", rejected_elsewhere))

    def contacts_msg(self) -> FootContacts:
        return FootContacts.FromString(state.contacts(self._vector(), b""))

    def imu_msg(self) -> Imu:
        return Imu.FromString(state.imu(self._vector(), b""))

    def truth_msg(self) -> BodyPose:
        return BodyPose.FromString(state.pose(self._vector(), b""))

    def clock_msg(self, lockstep: bool, rtf: float = 0.0) -> Clock:
        return Clock.FromString(state.clock(self._vector(lockstep, rtf), b""))
