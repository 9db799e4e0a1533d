"""`ragno view`: the live Rerun view of the robot (legs, feet, support polygon, path, camera).

Subscribes to the keys it draws, turns each message into rerun archetypes with the pure
`ragno.view.draw.ViewModel` and logs them on the timeline `stack_time` (the messages'
header stamps: sim time in simulation, wall time on hardware). Output: a viewer it
spawns (`--spawn`), a running viewer (`--connect rerun+http://host:9876/proxy`), an
.rrd file (`--save FILE.rrd`), or several at once; with none of them it spawns a viewer
when there is a display and otherwise saves to runs/view-<timestamp>.rrd.

`--connect` is shared with the Zenoh endpoints: a value with "://" is a rerun URL,
anything else (tcp/host:7447) a Zenoh endpoint.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import deque
from pathlib import Path

from ragno.config import ConfigError
from ragno.msgs import keys
from ragno.runtime.node import Node, run_main
from ragno.runtime.options import add_node_args, node_options_from_args

DRAWN = (
    keys.STATE_JOINTS,
    keys.STATE_CONTACTS,
    keys.STATE_IMU,
    keys.TRUTH_POSE,
    keys.STATE_ODOM,
    keys.CAMERA_IMAGE,
    keys.GAIT_PHASE,
    keys.PATH,
    keys.MAP,
    keys.LOG,
)
TIMELINE = "stack_time"
DEFAULT_SPAWN_URL = "rerun+http://127.0.0.1:9876/proxy"


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--save", metavar="FILE.rrd", help="write the view to an .rrd file")
    parser.add_argument(
        "--spawn", action="store_true", help="start a Rerun viewer and stream to it"
    )
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument(
        "--max-3d-hz",
        type=float,
        default=30.0,
        help="redraw the 3D robot at most this often (stack time; default 30)",
    )
    add_node_args(parser)
    parser.epilog = (
        "--connect URL with '://' (rerun+http://host:9876/proxy) streams to a "
        "running viewer; without, it is a Zenoh endpoint."
    )


def split_connect(values: list[str] | None) -> tuple[list[str], list[str]]:
    """(rerun URLs, Zenoh endpoints) from the --connect values."""
    values = values or []
    return [v for v in values if "://" in v], [v for v in values if "://" not in v]


def default_save_path(now: float | None = None) -> str:
    return str(Path("runs") / f"view-{time.strftime('%Y%m%d-%H%M%S', time.localtime(now))}.rrd")


def has_display(env=None) -> bool:
    env = os.environ if env is None else env
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def open_recording(save: str | None, spawn: bool, urls: list[str], robot: str):
    """A RecordingStream with the chosen sinks; returns (stream, description)."""
    import rerun as rr

    if not (save or spawn or urls):
        if has_display():
            spawn = True
        else:
            save = default_save_path()
    rec = rr.RecordingStream("ragno_view")
    rec.send_recording_name(f"{robot} live")
    sinks, what = [], []
    if save:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(save))
        what.append(f"file {save}")
    if spawn:
        rr.spawn(connect=False, recording=rec)
        urls = [*urls, DEFAULT_SPAWN_URL]
        what.append("a spawned viewer")
    for url in dict.fromkeys(urls):
        sinks.append(rr.GrpcSink(url))
        what.append(url)
    rec.set_sinks(*sinks)
    return rec, ", ".join(what)


class LiveView:
    """Zenoh callbacks enqueue; `pump()` (one thread) draws, so rerun's per-thread time holds."""

    def __init__(self, rec, max_3d_hz: float = 30.0):
        from ragno.view.draw import ViewModel, static_scene

        self.rec = rec
        self.model = ViewModel(max_3d_hz=max_3d_hz)
        self._q: deque = deque(maxlen=10000)  # a stalled viewer sheds the oldest
        self.drawn = 0
        self.t: float | None = None
        self._wall: bool | None = None
        for d in static_scene():
            rec.log(d.path, d.archetype, static=True)

    def enqueue(self, spec, msg, key: str = "") -> None:
        self._q.append((spec, msg, key))

    def _set_time(self, t: float) -> None:
        if self._wall is None:  # one clock per session: sim or wall
            self._wall = t > 1e9
        if self._wall:
            self.rec.set_time(TIMELINE, timestamp=t)
        else:
            self.rec.set_time(TIMELINE, duration=t)

    def pump(self) -> int:
        from ragno.msgs.stamps import time_s

        n = 0
        while self._q:
            spec, msg, key = self._q.popleft()
            t = time_s(msg)
            # Logs come from every service on its own clock: put them at the stack time.
            if spec is not keys.LOG and t is not None:
                self.t = t
            if self.t is not None:
                self._set_time(self.t)
            service = key.rsplit("/", 1)[-1] if spec is keys.LOG else ""
            for d in self.model.handle(spec, msg, self.t, service=service):
                self.rec.log(d.path, d.archetype, static=d.static)
            n += 1
        self.drawn += n
        return n


def main(args: argparse.Namespace) -> int:
    urls, endpoints = split_connect(getattr(args, "connect", None))
    args.connect = endpoints or None
    opts = node_options_from_args(args)
    if args.duration is not None and args.duration <= 0:
        raise ConfigError("--duration must be > 0")
    rec, where = open_recording(args.save, args.spawn, urls, opts.robot)
    try:
        with Node("viewer", opts) as node:
            view = LiveView(rec, args.max_3d_hz)
            for spec in DRAWN:
                node.subscribe(spec, lambda m, k, s=spec: view.enqueue(s, m, k), raw_key=True)
            node.add_stat("drawn", lambda: view.drawn)
            node.log.info("viewer: drawing robot %s to %s", opts.robot, where)
            end = None if args.duration is None else time.monotonic() + args.duration
            node.ready()
            while not node.stopping and (end is None or time.monotonic() < end):
                if not view.pump():
                    node.sleep(0.01)
            view.pump()
            node.log.info("viewer: drew %d messages", view.drawn)
    finally:
        rec.flush(timeout_sec=10.0)
        rec.disconnect()
    print(f"view: {where}", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    return run_main(main, args)
