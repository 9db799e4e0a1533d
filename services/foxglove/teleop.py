"""Foxglove Teleop -> cmd/velocity: geometry_msgs/Twist (JSON) checked, limited, timed out.

The Foxglove app's Teleop panel advertises a client channel (schema `geometry_msgs/Twist`
or `geometry_msgs/msg/Twist`, encoding `json`) and publishes on it at its publish rate.
Each message is parsed strictly (`parse_twist`): a JSON object whose `linear` and
`angular` are objects of finite numbers; anything else is refused and counted, and never
reaches the gait. The speed is limited to `max_speed` (the direction kept) and the yaw
rate to `max_yaw_rate`. When the client stops publishing for `timeout_s`, unadvertises
or disconnects, one zero command stops the robot.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

TWIST_SCHEMAS = ("geometry_msgs/Twist", "geometry_msgs/msg/Twist")
TWIST_ENCODING = "json"
AXES = ("x", "y", "z")
MAX_MESSAGE_BYTES = 4096  # a Twist is ~100 bytes of JSON; more is not one
WARN_EVERY_S = 1.0  # refusals are all counted, and said at most this often


class TwistError(ValueError):
    """A client message that is not a usable geometry_msgs/Twist (the reason says why)."""


def _vector(obj: dict, name: str) -> tuple[float, float, float]:
    vec = obj.get(name, {})
    if not isinstance(vec, dict):
        raise TwistError(f"{name} is {type(vec).__name__}, not an object with x, y, z")
    out = []
    for axis in AXES:
        v = vec.get(axis, 0.0)
        # bool is an int in Python; true/false is not a speed.
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TwistError(f"{name}.{axis} is {v!r}, not a number")
        if not math.isfinite(v):
            raise TwistError(f"{name}.{axis} is {v!r}, not finite")
        out.append(float(v))
    return out[0], out[1], out[2]


def parse_twist(data: bytes) -> tuple[float, float, float]:
    """(vx, vy, wz) of a geometry_msgs/Twist in JSON; TwistError if it is not one."""
    if len(data) > MAX_MESSAGE_BYTES:
        raise TwistError(f"{len(data)} bytes is too long for a Twist")
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TwistError(f"not JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise TwistError(f"a Twist is a JSON object, not {type(obj).__name__}")
    unknown = set(obj) - {"linear", "angular"}
    if unknown:
        raise TwistError(f"unknown fields {sorted(unknown)} (a Twist has linear, angular)")
    vx, vy, _ = _vector(obj, "linear")
    _, _, wz = _vector(obj, "angular")
    return vx, vy, wz


def limit(
    vx: float, vy: float, wz: float, max_speed: float, max_yaw_rate: float
) -> tuple[float, float, float]:
    """The speed scaled down to max_speed (same direction), the yaw rate clipped."""
    speed = math.hypot(vx, vy)
    if speed > max_speed:
        k = max_speed / speed
        vx, vy = vx * k, vy * k
    return vx, vy, max(-max_yaw_rate, min(max_yaw_rate, wz))


@dataclass
class TeleopLimits:
    topic: str = "/cmd_vel"
    timeout_s: float = 1.5
    max_speed: float = 0.15
    max_yaw_rate: float = 0.6


class Teleop:
    """Client channels -> velocity commands through `send(vx, vy, wz)`; `check()` times out.

    Called from the WebSocket server's threads (advertise, data, unadvertise) and from the
    service's loop (`check`), hence the lock.
    """

    def __init__(
        self,
        limits: TeleopLimits,
        send: Callable[[float, float, float], None],
        warn: Callable[[str], None],
        clock: Callable[[], float] = time.monotonic,
    ):
        self.limits = limits
        self._send, self._warn, self._clock = send, warn, clock
        self._lock = threading.Lock()
        self._channels: set[tuple[int, int]] = set()  # (client id, client channel id)
        self._last: float | None = None  # when the last accepted Twist came; None: stopped
        self._driver: tuple[int, int] | None = None  # the channel that sent it
        self.accepted = 0
        self.rejected = 0
        self.timeouts = 0
        self._warned_at = -WARN_EVERY_S

    def advertise(self, client_id: int, channel_id: int, topic: str, schema: str, enc: str):
        """A client channel: taken if it is a JSON Twist on the teleop topic, else refused."""
        if topic != self.limits.topic:
            self._warn(f"client channel {topic!r} ignored: teleop listens on {self.limits.topic}")
            return
        if schema not in TWIST_SCHEMAS or enc != TWIST_ENCODING:
            self._warn(
                f"client channel {topic!r} refused: {schema or 'no schema'} in {enc!r}; "
                f"teleop takes {' or '.join(TWIST_SCHEMAS)} in json"
            )
            return
        with self._lock:
            self._channels.add((client_id, channel_id))

    def message(self, client_id: int, channel_id: int, data: bytes) -> None:
        if (client_id, channel_id) not in self._channels:
            return
        try:
            v = limit(*parse_twist(data), self.limits.max_speed, self.limits.max_yaw_rate)
        except TwistError as exc:
            with self._lock:
                self.rejected += 1
                n, now = self.rejected, self._clock()
                quiet = now - self._warned_at < WARN_EVERY_S
                self._warned_at = self._warned_at if quiet else now
            if not quiet:
                self._warn(f"teleop message refused ({exc}); {n} refused so far")
            return
        with self._lock:
            self.accepted += 1
            self._last = self._clock()
            self._driver = (client_id, channel_id)
            self._send(*v)

    def unadvertise(self, client_id: int, channel_id: int) -> None:
        """The channel went away (or the client disconnected): stop now if it was driving."""
        with self._lock:
            self._channels.discard((client_id, channel_id))
            if self._last is not None and self._driver == (client_id, channel_id):
                self._stop()

    def check(self) -> bool:
        """Stop the robot if no Twist came for timeout_s; True if it stopped it now."""
        with self._lock:
            if self._last is None or self._clock() - self._last < self.limits.timeout_s:
                return False
            self.timeouts += 1
            self._stop()
            return True

    def release(self) -> None:
        """Stop the robot if a client is driving it (the server is going away)."""
        with self._lock:
            if self._last is not None:
                self._stop()

    @property
    def driving(self) -> bool:
        return self._last is not None

    def _stop(self) -> None:
        self._last = self._driver = None
        self._send(0.0, 0.0, 0.0)
