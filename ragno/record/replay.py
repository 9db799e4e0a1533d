"""`ragno replay FILE`: republish an MCAP recording on its original keys, with its original timing.

The bytes go out exactly as recorded, spaced by the recorded receive times (log time),
scaled by `--speed` or not at all (`--as-fast-as-possible`), so a recording stands in
for the sim (or the robot) for every consumer. `--robot NAME` rewrites the key prefix
ragno/<recorded robot>/ to ragno/NAME/. Derived channels (topics starting with "/") are
not Zenoh keys and are never published; health/* and log/* describe the services of the
recording and are skipped unless --with-health-log. Files cut short by a crash replay
up to their last complete chunk, damaged chunks are skipped; what was lost is said on
stderr (and under "lost" in --json), and a file of which nothing could be read exits 1.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import zenoh

from ragno.config import ConfigError
from ragno.msgs import keys
from ragno.msgs.keyspec import ROOT
from ragno.record import mcap_io
from ragno.runtime.node import Node, run_main
from ragno.runtime.options import add_node_args, node_options_from_args

_SKIP_DEFAULT = (keys.HEALTH, keys.LOG)
PROGRESS_EVERY_S = 1.0  # between progress lines
MATCH_POLL_S = 0.05  # while waiting for subscribers
LINK_SETTLE_S = 0.5  # after the first match, for the other peers' links


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="an MCAP recording (ragno record)")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="time scale: 2 = twice as fast (default 1, the original timing)",
    )
    pace.add_argument(
        "--as-fast-as-possible",
        action="store_true",
        help="no waiting between messages (publishers then block, not drop)",
    )
    parser.add_argument("--loop", action="store_true", help="start again at the end")
    parser.add_argument(
        "--keys",
        metavar="EXPR",
        help="only keys matching these expressions, comma separated: absolute "
        "or relative to the recorded ragno/<robot>/ (default: all)",
    )
    parser.add_argument(
        "--with-health-log",
        action="store_true",
        help="also republish the recorded health/* and log/*",
    )
    parser.add_argument(
        "--block",
        action="store_true",
        help="reliable, blocking publishers for every key: nothing dropped on "
        "a congested link (default: each key's registry QoS)",
    )
    parser.add_argument(
        "--wait-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S s for a subscriber of a replayed key to appear",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    add_node_args(parser)  # --robot NAME: the robot to publish as (rewrites the prefix)


def recorded_robot(path: str) -> str | None:
    """The robot a recording is of: its metadata, else its first ragno/<robot>/ topic."""
    s = mcap_io.summary(path)
    if s is not None:
        robot = s.metadata.get("ragno.recording", {}).get("robot")
        if robot:
            return robot
        topics = s.per_topic
    else:
        topics = mcap_io.McapScan(path).scan().per_topic
    for t in topics:
        split = mcap_io.split_key(t)
        if split:
            return split[0]
    return None


class KeyFilter:
    """Which recorded topics to republish."""

    def __init__(self, exprs: str | None, robot: str | None, with_health_log: bool):
        self.exprs = []
        for part in (p.strip() for p in (exprs or "").split(",")):
            if part:
                full = (
                    part
                    if part.startswith(f"{ROOT}/") or robot is None
                    else f"{ROOT}/{robot}/{part}"
                )
                self.exprs.append(zenoh.KeyExpr(full))
        self.with_health_log = with_health_log
        self._cache: dict[str, bool] = {}

    def __call__(self, topic: str) -> bool:
        ok = self._cache.get(topic)
        if ok is None:
            ok = self._cache[topic] = self._decide(topic)
        return ok

    def _decide(self, topic: str) -> bool:
        if mcap_io.split_key(topic) is None:
            return False  # derived channels (/tf ...) are not Zenoh keys
        if not self.with_health_log and mcap_io.spec_for_key(topic) in _SKIP_DEFAULT:
            return False
        if self.exprs:
            ke = zenoh.KeyExpr(topic)
            return any(e.intersects(ke) for e in self.exprs)
        return True


class Replayer:
    """Publishes a recording through a Node's session; counts what it sent."""

    def __init__(
        self,
        node: Node,
        path: str,
        target_robot: str | None,
        keep: KeyFilter,
        speed: float,
        afap: bool,
        block: bool = False,
    ):
        self.node, self.path, self.robot, self.keep = node, path, target_robot, keep
        self.speed, self.afap, self.block = speed, afap, block
        self._pubs: dict[str, tuple[zenoh.Publisher, str]] = {}
        self.sent: dict[str, int] = {}
        self.total = 0
        self.position_s = 0.0  # recording time reached, s
        self.lag_s = 0.0  # worst lateness against the schedule
        self.scan = mcap_io.ScanResult()  # what the last pass could read of the file

    def publisher(self, topic: str) -> tuple[zenoh.Publisher, str]:
        """(publisher, key) of a recorded topic, with the registry's QoS for the key."""
        entry = self._pubs.get(topic)
        if entry is None:
            key = mcap_io.rewrite_robot(topic, self.robot) if self.robot else topic
            spec = mcap_io.spec_for_key(topic)
            q = {}
            if self.afap or self.block:  # unpaced: block rather than drop on a full link
                q["congestion_control"] = zenoh.CongestionControl.BLOCK
            if self.block:
                q["reliability"] = zenoh.Reliability.RELIABLE
            pub = self.node.raw_publisher(key, spec.qos if spec is not None else None, **q)
            entry = self._pubs[topic] = (pub, key)
        return entry

    def declare_all(self, topics) -> None:
        for t in topics:
            if self.keep(t):
                self.publisher(t)

    def matched(self) -> bool:
        return any(bool(p.matching_status) for p, _ in self._pubs.values())

    def play_once(self, progress) -> bool:
        """One pass over the file; False if stopped."""
        start = time.monotonic()
        first = None
        scan = mcap_io.McapScan(self.path)
        for m in scan.messages():
            self.scan = scan.result
            if self.node.stopping:
                return False
            if not self.keep(m.topic):
                continue
            if first is None:
                first = m.log_time
            self.position_s = (m.log_time - first) * 1e-9
            if not self.afap:
                delay = start + self.position_s / self.speed - time.monotonic()
                if delay > 0:
                    if self.node.sleep(delay):
                        return False
                else:
                    self.lag_s = max(self.lag_s, -delay)
            pub, key = self.publisher(m.topic)
            pub.put(m.data)
            self.sent[key] = self.sent.get(key, 0) + 1
            self.total += 1
            progress()
        self.scan = scan.result
        return True


def losses(scan: mcap_io.ScanResult, info: mcap_io.FileSummary | None, size: int) -> list[str]:
    """What a pass could not read, in words (empty: the whole file was read)."""
    out = []
    if scan.truncated:
        out.append(
            f"the file is cut short: {size - scan.complete_bytes} of its {size} bytes "
            "after the last complete record could not be read (the writer never finished)"
        )
    if scan.bad_chunks:
        out.append(f"{scan.bad_chunks} damaged chunk(s) skipped, with their messages")
    if info is not None and info.messages > scan.messages:
        out.append(
            f"{info.messages - scan.messages} of the {info.messages} recorded "
            "messages could not be read"
        )
    return out


def _check_args(args: argparse.Namespace) -> None:
    """ConfigError unless the file is a readable MCAP and the speed positive."""
    path = args.file
    try:
        with open(path, "rb") as f:
            if f.read(8) != mcap_io.MAGIC:
                raise ConfigError(f"{path} is not an MCAP file")
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    if args.speed <= 0:
        raise ConfigError("--speed must be > 0")


def _wait_for_subscribers(node: Node, rep: Replayer, seconds: float) -> None:
    """Until a publisher has a subscriber, at most `seconds`."""
    end = time.monotonic() + seconds
    while not rep.matched() and time.monotonic() < end and not node.stopping:
        node.sleep(MATCH_POLL_S)
    node.sleep(LINK_SETTLE_S)  # matching is announced before every peer link is up


class _Progress:
    """A progress line on stderr at most every PROGRESS_EVERY_S (none with --quiet)."""

    def __init__(self, rep: Replayer, total_s: str, pace: str, quiet: bool):
        self.rep, self.total_s, self.pace, self.quiet = rep, total_s, pace, quiet
        self.last = 0.0

    def __call__(self) -> None:
        now = time.monotonic()
        if not self.quiet and now - self.last >= PROGRESS_EVERY_S:
            self.last = now
            rep = self.rep
            print(
                f"replay {rep.position_s:7.1f} / {self.total_s} s  {rep.total} messages  "
                f"({self.pace})",
                file=sys.stderr,
                flush=True,
            )


def _print_result(rep: Replayer, passes: int, took: float, total_s, pace, rewrite) -> None:
    print(
        f"replayed {rep.total} messages on {len(rep.sent)} keys in {took:.2f} s "
        f"({passes} pass{'es' if passes != 1 else ''}, recording {total_s} s, "
        f"{pace}, worst lag {rep.lag_s * 1e3:.1f} ms){rewrite}"
    )
    for key, n in sorted(rep.sent.items()):
        print(f"  {n:8d}  {key}")


def main(args: argparse.Namespace) -> int:
    _check_args(args)
    path = args.file
    opts = node_options_from_args(args)
    original = recorded_robot(path)
    target = args.robot or original or opts.robot
    opts.robot = target
    info = mcap_io.summary(path)
    duration = (info.end_ns - info.start_ns) * 1e-9 if info else None
    keep = KeyFilter(args.keys, original, args.with_health_log)
    with Node("replay", opts) as node:
        rewrite_to = target if target != original else None
        rep = Replayer(
            node, path, rewrite_to, keep, args.speed, args.as_fast_as_possible, args.block
        )
        if info is not None:
            rep.declare_all(info.per_topic)
        node.add_stat("messages", lambda: rep.total)
        node.add_stat("position_s", lambda: rep.position_s)
        node.ready()
        if args.wait_subscribers > 0:
            _wait_for_subscribers(node, rep, args.wait_subscribers)
        t0 = time.monotonic()
        total_s = f"{duration:.1f}" if duration is not None else "?"
        pace = "as fast as possible" if args.as_fast_as_possible else f"x{args.speed:g}"
        rewrite = f" as robot {target}" if rep.robot else ""
        node.log.info("replaying %s (%s s, %s)%s", path, total_s, pace, rewrite)
        progress = _Progress(rep, total_s, pace, args.quiet)
        passes = 0
        while rep.play_once(progress):
            passes += 1
            if not args.loop:
                break
        took = time.monotonic() - t0
        lost = losses(rep.scan, info, os.path.getsize(path))
        result = {
            "file": path,
            "messages": rep.total,
            "keys": len(rep.sent),
            "passes": passes,
            "seconds": round(took, 3),
            "recording_s": duration,
            "robot": target,
            "recorded_robot": original,
            "max_lag_s": round(rep.lag_s, 4),
            "per_key": rep.sent,
            "stopped": node.stopping,
            "read": rep.scan.messages,
            "lost": lost,
        }
        if args.json:
            print(json.dumps(result, indent=2))
        else:
            _print_result(rep, passes, took, total_s, pace, rewrite)
    for what in lost:
        print(f"warning: {path}: {what}", file=sys.stderr)
    if rep.scan.messages == 0 and lost and not result["stopped"]:
        print(f"error: nothing could be read from {path}", file=sys.stderr)
        return 1
    return 0


def run(args: argparse.Namespace) -> int:
    return run_main(main, args)
