"""Who drives and how: the operator's lease, continuous driving with a dead-man, e-stop, paths.

One page at a time holds the lease (the others see who and watch); only its drive, short
step and path commands are taken. The e-stop is everyone's: any page may stop the robot.

Continuous mode: the page repeats its drive command every 50 ms while a key or the
joystick is held and sends a zero when it is released; the console stops the robot
itself when no repeat came for `deadman_s` (a page that froze or lost its connection),
and when the holder's connection closes. Each of these stops is the gait's stop, the
fastest it has (`_halt`). While driving, cmd/velocity goes out at
VELOCITY_HZ, stamped on the sim's clock when there is one (a lockstep gait applies a
command at its stamp).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

from ragno.msgs import GaitCommand, GaitType, Path, VelocityCommand, Waypoint
from ragno.msgs.stamps import TimeBase

log = logging.getLogger("ragno.console")
VELOCITY_HZ = 10.0  # cmd/velocity rate while driving (the key's nominal rate)
MAX_VX, MAX_VY, MAX_WZ = 0.2, 0.15, 0.8  # m/s, m/s, rad/s: what the page may ask
HOME_AFTER_S = 0.6  # s after a dead-man stop that the feet are stepped home
MAX_WAYPOINTS = 50
MAP_LIMIT_M = 50.0  # waypoints farther from the origin are refused
GAIT_TYPES = {
    "tripod": GaitType.GAIT_TRIPOD,
    "ripple": GaitType.GAIT_RIPPLE,
    "wave": GaitType.GAIT_WAVE,
}


class CommandError(ValueError):
    """A page's command refused; str() tells the operator why."""


@dataclass
class Client:
    """One connected page."""

    id: int
    addr: str

    @property
    def name(self) -> str:
        return f"operator {self.id} ({self.addr})"


class Publishers:
    """The console's command keys, stamped on the sim's clock when known."""

    def __init__(self, velocity, gait, path, clock):
        self.velocity, self.gait, self.path = velocity, gait, path
        self.clock = clock  # () -> sim time or None
        self.last_velocity: tuple[float, float, float] | None = None
        # the latest stamp sent: a lockstep short step's commands wait at the gait until
        # their ticks, so a stop must be repeated at that stamp or they would undo it
        self.latest_stamp = -math.inf
        self.timebase = TimeBase()

    def _now(self) -> float | None:
        """The sim's time; a restarted sim clock forgets the stamps sent on the old one (a
        stop repeated at such a stamp would be held by the gait until the new clock got
        there, and stop the robot then)."""
        t = self.clock()
        if t is not None and self.timebase.restarted(t):
            self.latest_stamp = -math.inf
        return t

    def _stamped(self, stamp: float | None) -> float | None:
        stamp = self.stamp() if stamp is None else stamp
        if stamp is not None:
            self.latest_stamp = max(self.latest_stamp, stamp)
        return stamp

    def held_after_now(self) -> float | None:
        """The stamp of commands sent for a later tick (lockstep), None if there are none."""
        now = self._now()
        return self.latest_stamp if now is not None and self.latest_stamp > now else None

    def stamp(self, ahead: float = 0.0) -> float | None:
        t = self._now()
        return None if t is None else t + ahead

    def put_velocity(self, v: tuple[float, float, float], stamp: float | None = None) -> None:
        msg = VelocityCommand(vx=v[0], vy=v[1], wz=v[2])
        self.velocity.put(msg, stamp=self._stamped(stamp))
        self.last_velocity = v

    def put_gait(self, action: int, gait: str | None = None, stamp: float | None = None) -> None:
        msg = GaitCommand(
            action=action, gait=GAIT_TYPES[gait] if gait else GaitType.GAIT_UNSPECIFIED
        )
        self.gait.put(msg, stamp=self._stamped(stamp))

    def put_path(self, waypoints: list[tuple[float, float]]) -> None:
        msg = Path(waypoints=[Waypoint(x=x, y=y) for x, y in waypoints], frame_id="world")
        self.path.put(msg, stamp=self.stamp())


def twist(data: dict) -> tuple[float, float, float]:
    """(vx, vy, wz) from a drive command, each finite and within the console's limits."""
    out = []
    for name, hi in (("vx", MAX_VX), ("vy", MAX_VY), ("wz", MAX_WZ)):
        v = data.get(name, 0.0)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise CommandError(f"drive: {name} must be a number, got {v!r}")
        if abs(v) > hi + 1e-9:
            raise CommandError(f"drive: {name} {v} is beyond +-{hi}")
        out.append(float(v))
    return (out[0], out[1], out[2])


def waypoints(data: dict) -> list[tuple[float, float]]:
    """World (x, y) waypoints from a path command, checked."""
    pts = data.get("waypoints")
    if not isinstance(pts, list) or not 1 <= len(pts) <= MAX_WAYPOINTS:
        raise CommandError(f"path: 1 to {MAX_WAYPOINTS} waypoints [[x, y], ...]")
    out = []
    for p in pts:
        ok = isinstance(p, list) and len(p) == 2
        ok = ok and all(isinstance(v, (int, float)) and math.isfinite(v) for v in p)
        if not ok or max(abs(p[0]), abs(p[1])) > MAP_LIMIT_M:
            raise CommandError(f"path: waypoint {p!r} is not [x, y] within {MAP_LIMIT_M} m")
        out.append((float(p[0]), float(p[1])))
    return out


class Operator:
    """The lease, continuous driving, e-stop and path mode. Thread-safe."""

    def __init__(self, pubs: Publishers, deadman_s: float, notify=None):
        self.pubs = pubs
        self.deadman_s = deadman_s
        self.notify = notify or (lambda text: None)  # a line for every page's event list
        self._lock = threading.RLock()
        self.holder: Client | None = None
        self.estopped = False
        self.mode = "idle"  # idle | drive | step | path
        self._drive: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._drive_at = 0.0  # monotonic time of the last drive refresh
        self._sent_at = 0.0
        self.path: list[tuple[float, float]] = []
        self.walking = False  # a walk action sent since the last stop
        self.on_cancel = lambda: None  # the short-step runner's cancel, set by main
        self._home_at: float | None = None  # when a halted robot re-homes its feet

    # ------------------------------------------------------------------ the lease
    def take(self, client: Client) -> None:
        with self._lock:
            if self.holder is not None and self.holder.id != client.id:
                raise CommandError(f"{self.holder.name} is driving; watch, or wait for the lease")
            self.holder = client
        self.notify(f"{client.name} took the controls")

    def release(self, client: Client, why: str = "released the controls") -> None:
        with self._lock:
            if self.holder is None or self.holder.id != client.id:
                return
            if self.mode == "drive":
                self._halt()
            else:
                self._stop_motion()
            self.holder = None
        self.notify(f"{client.name} {why}")

    def require(self, client: Client) -> None:
        """CommandError unless `client` holds the lease and the e-stop is clear."""
        if self.holder is None or self.holder.id != client.id:
            who = self.holder.name if self.holder else "nobody"
            raise CommandError(f"take the controls first ({who} holds them)")
        if self.estopped:
            raise CommandError("emergency stop is on: resume first")

    # ------------------------------------------------------------------ commands
    def drive(self, client: Client, v: tuple[float, float, float]) -> None:
        with self._lock:
            self.require(client)
            if self.mode in ("step", "path"):
                raise CommandError(f"a {self.mode} is running: wait for it or stop it")
            self._drive, self._drive_at = v, time.monotonic()
            moving = any(abs(x) > 0 for x in v)
            if not moving:
                if self.mode == "drive":
                    self._halt()  # released
                return
            if not self.walking:
                self.pubs.put_gait(GaitCommand.ACTION_WALK)
                self.walking = True
            self.mode, self._home_at = "drive", None
            # a change goes out at once; the same twist at VELOCITY_HZ (tick)
            if (
                v != self.pubs.last_velocity
                or time.monotonic() - self._sent_at >= 1.0 / VELOCITY_HZ
            ):
                self.pubs.put_velocity(v)
                self._sent_at = time.monotonic()

    def start_path(self, client: Client, pts: list[tuple[float, float]]) -> None:
        with self._lock:
            self.require(client)
            if self.mode == "step":
                raise CommandError("a short step is running: wait for it or stop it")
            if not self.walking:
                self.pubs.put_gait(GaitCommand.ACTION_WALK)
                self.walking = True
            self.path, self.mode = pts, "path"
            self.pubs.put_path(pts)
        self.notify(f"path of {len(pts)} waypoint(s) sent to the planner")

    def estop(self, client: Client) -> None:
        """Stand and hold: zero velocity, the gait's stop, the planner's path cleared."""
        with self._lock:
            self.estopped = True
            self._stop_motion(gait_stop=True)
        self.on_cancel()
        log.warning("emergency stop by %s", client.name)
        self.notify(f"EMERGENCY STOP by {client.name}: standing, holding")

    def resume(self, client: Client) -> None:
        with self._lock:
            if self.holder is None or self.holder.id != client.id:
                raise CommandError("only the operator holding the controls may resume")
            self.estopped = False
            self.pubs.put_gait(GaitCommand.ACTION_WALK)
            self.walking = True
        self.notify(f"{client.name} resumed after the emergency stop")

    def stop(self, client: Client) -> None:
        """A normal stop (not the e-stop): what runs ends, the robot stands."""
        with self._lock:
            self.require(client)
            self._stop_motion()
        self.on_cancel()

    def _halt(self) -> None:
        """The dead-man's stop (a released key, a silent or closed page): the gait's stop
        (swing feet down within 0.2 s, the body stopped at three times its acceleration
        limit), then after HOME_AFTER_S a walk at zero speed, which steps the feet back
        to their neutral stance (a short step's prediction starts from it)."""
        self._stop_motion(gait_stop=True)
        self._home_at = time.monotonic() + HOME_AFTER_S

    def _stop_motion(self, gait_stop: bool = False) -> None:
        if self.mode == "path":
            self.pubs.put_path([])  # an empty path: the planner stops following
        self.mode, self._drive, self.path = "idle", (0.0, 0.0, 0.0), []
        self._home_at = None
        later = self.pubs.held_after_now()
        for stamp in (None,) if later is None else (None, later):
            self.pubs.put_velocity((0.0, 0.0, 0.0), stamp=stamp)
            if gait_stop:
                self.pubs.put_gait(GaitCommand.ACTION_STOP, stamp=stamp)
        if gait_stop:
            self.walking = False

    def disconnected(self, client: Client) -> None:
        self.release(client, "disconnected: the robot was stopped, the controls are free")

    # ------------------------------------------------------------------ the loop
    def tick(self) -> None:
        """Called often (50 Hz): the dead-man, and the drive command at its rate."""
        now = time.monotonic()
        with self._lock:
            if self._home_at is not None and now >= self._home_at:
                self._home_at = None
                if self.mode == "idle" and not self.estopped:
                    self.pubs.put_gait(GaitCommand.ACTION_WALK)
                    self.walking = True
            if self.mode != "drive":
                return
            if now - self._drive_at > self.deadman_s:
                self._halt()
                who = self.holder.name if self.holder else "the page"
                log.warning("dead-man: no drive command from %s for %.2f s", who, self.deadman_s)
                self.notify(f"dead-man: no drive command for {self.deadman_s:.2f} s, stopped")
                return
            if now - self._sent_at >= 1.0 / VELOCITY_HZ:
                self.pubs.put_velocity(self._drive)
                self._sent_at = now

    def status(self) -> dict:
        with self._lock:
            return {
                "holder": None
                if self.holder is None
                else {"id": self.holder.id, "name": self.holder.name},
                "estop": self.estopped,
                "mode": self.mode,
                "drive": list(self._drive),
                "path": [list(p) for p in self.path],
            }
