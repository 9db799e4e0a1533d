"""The vision service's pose step: camera frames, the stance feet and the leg odometry in, the
fused pose (state/pose) out.

Each frame is matched with the robot's state of the same stamp: the floor plane under the
body from the stance feet (state/joints; the foot switches, or the gait's stance legs when
fewer than three switches are closed) and the leg + gyro odometry (state/odometry). A
frame whose odometry has not arrived yet waits for it (a few frames at most), so the
result depends on the stamps, not on the arrival order. The visual odometry and the
fusion are `ragno.nav.vo` and `ragno.nav.fusion`.
"""

from __future__ import annotations

import threading
from collections import OrderedDict, deque

import numpy as np

from ragno.msgs import BodyPose
from ragno.msgs.stamps import stamp_s
from ragno.nav.fusion import PoseFusion, between
from ragno.nav.vo import Ground, GroundCamera, GroundVO, ground_from_feet

MATCH_S = 0.005  # stamps this close are the same tick
KEEP_TICKS = 100  # robot state kept per key, by stamp (2 s at 50 Hz)
MAX_ODOM_GAP_S = 0.1  # odometry samples farther apart do not interpolate a frame's
MAX_WAITING_FRAMES = 5  # frames waiting for their odometry; older ones are dropped
# The detection's floor is that of the stance feet GROUND_LAG_S before the frame: the state
# of that tick was published two ticks before the frame (in lockstep, with a gait round
# trip between), so it is in when the frame comes, whatever the load; the body's attitude
# changes little in 0.04 s.
GROUND_LAG_S = 0.04


def _key(t: float) -> int:
    return int(round(t / MATCH_S))


class _ByStamp(OrderedDict):
    """The last KEEP_TICKS values by stamp."""

    def put(self, t: float, value) -> None:
        self[_key(t)] = value
        while len(self) > KEEP_TICKS:
            self.popitem(last=False)


class PoseTracker:
    """State in from the callbacks, `frame(gray, t)` per camera frame; returns the poses
    that are ready (a frame's pose once its odometry is known)."""

    def __init__(self, max_range: float = 1.2):
        self.max_range = max_range
        self._lock = threading.Lock()
        self._joints = _ByStamp()
        self._contacts = _ByStamp()
        self._stance = _ByStamp()
        self._odom: deque = deque(maxlen=KEEP_TICKS)  # (t, x, y, yaw, z)
        self._waiting: deque = deque()
        self.vo: GroundVO | None = None
        self.fusion: PoseFusion | None = None
        self._last: tuple[float, np.ndarray] | None = None  # (t, odometry x y yaw)
        self.dropped_frames = 0

    # ------------------------------------------------------------------ robot state
    def on_joints(self, msg) -> None:
        with self._lock:
            self._joints.put(stamp_s(msg), np.asarray(msg.position, dtype=float))

    def on_contacts(self, msg) -> None:
        with self._lock:
            self._contacts.put(stamp_s(msg), np.asarray(msg.contact, dtype=bool))

    def on_phase(self, msg) -> None:
        with self._lock:
            self._stance.put(stamp_s(msg), np.array([not leg.swing for leg in msg.legs]))

    def on_odometry(self, msg) -> list[BodyPose]:
        with self._lock:
            self._odom.append((stamp_s(msg), msg.x, msg.y, msg.yaw, msg.z, msg.roll, msg.pitch))
            return self._drain()

    def _ground_at(self, t: float) -> Ground | None:
        """The floor plane of the stance feet at stamp t (None: that tick's state is missing)."""
        k = _key(t)
        q, c = self._joints.get(k), self._contacts.get(k)
        if q is None or c is None or len(q) != 18 or len(c) != 6:
            return None
        stance = c if c.sum() >= 3 else self._stance.get(k)
        if stance is None or len(stance) != 6:
            return None
        return ground_from_feet(q, stance)

    def ground_before(self, t: float, lag: float = GROUND_LAG_S) -> Ground | None:
        """The floor of the stance feet at the latest tick stamped up to t - lag (None: no
        state that old yet)."""
        with self._lock:
            last = _key(t - lag)
            for k in sorted((k for k in self._joints if k <= last), reverse=True)[:5]:
                g = self._ground_at(k * MATCH_S)
                if g is not None:
                    return g
        return None

    # ---------------------------------------------------------------------- frames
    def frame(self, gray: np.ndarray, t: float) -> list[BodyPose]:
        with self._lock:
            if self.vo is None or self.vo.cam.width != gray.shape[1]:
                cam = GroundCamera.front(gray.shape[1], gray.shape[0])
                self.vo = GroundVO(cam, self.max_range)
            self._waiting.append((t, gray))
            while len(self._waiting) > MAX_WAITING_FRAMES:
                self._waiting.popleft()
                self.dropped_frames += 1
                self.vo.reset()
            return self._drain()

    def _odometry_at(self, t: float):
        """The odometry at stamp t, interpolated between the samples around it: in real time
        the gait stamps its outputs off the sim's tick grid (None: no samples around t)."""
        rows = list(self._odom)
        for row in reversed(rows):
            if abs(row[0] - t) <= MATCH_S:
                return row
        for i in range(len(rows) - 1, 0, -1):
            a, b = rows[i - 1], rows[i]
            if a[0] - MATCH_S <= t <= b[0] + MATCH_S:
                if b[0] - a[0] > MAX_ODOM_GAP_S:
                    return None
                w = 0.0 if b[0] <= a[0] else min(max((t - a[0]) / (b[0] - a[0]), 0.0), 1.0)
                yaw = a[3] + w * ((b[3] - a[3] + np.pi) % (2 * np.pi) - np.pi)
                mid = [a[k] + w * (b[k] - a[k]) for k in (1, 2, 4, 5, 6)]
                return (t, mid[0], mid[1], yaw, mid[2], mid[3], mid[4])
        return None

    def _drain(self) -> list[BodyPose]:
        out = []
        while self._waiting:
            t, gray = self._waiting[0]
            if not self._odom or self._odom[-1][0] < t - MATCH_S:
                break  # its odometry (sent after the tick's state) is still on the way
            self._waiting.popleft()
            odom, ground = self._odometry_at(t), self._ground_at(t)
            if odom is None or ground is None:
                self.vo.reset()
                continue
            out.append(self._fuse(t, gray, ground, odom))
        return out

    def _fuse(self, t: float, gray, ground: Ground, odom) -> BodyPose:
        legs_pose = np.array(odom[1:4])
        # The legs' step since the last frame tells the tracker where the floor went.
        guess = None if self._last is None else between(self._last[1], legs_pose)
        inc = self.vo.step(gray, ground, guess)
        if self.fusion is None:
            self.fusion = PoseFusion(*legs_pose)
            pose, dt = self.fusion.pose, 0.0
        else:
            t0, legs0 = self._last
            dt = t - t0
            before = self.fusion.pose.copy()
            pose = self.fusion.step(dt, between(legs0, legs_pose), inc)
            step = between(before, pose)
        self._last = (t, legs_pose)
        msg = BodyPose(
            x=float(pose[0]),
            y=float(pose[1]),
            z=float(odom[4]),
            roll=float(odom[5]),
            pitch=float(odom[6]),
            yaw=float(pose[2]),
            source="fused",
        )
        if dt > 0:
            msg.vx, msg.vy = float(pose[0] - before[0]) / dt, float(pose[1] - before[1]) / dt
            msg.wz = float(step[2]) / dt
        msg.header.stamp.FromNanoseconds(int(round(t * 1e9)))
        msg.header.frame_id = "world"
        return msg
