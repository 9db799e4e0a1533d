"""The recorder service: `ragno record` writes everything under ragno/<robot>/** to an MCAP file.

The Zenoh callback only stamps the receive time and appends the raw bytes to a queue; a
writer thread looks the key up in the registry (channel = the key, schema = its protobuf
type, embedded), takes the publish time from the message's stamp, writes zstd chunks and
closes a chunk at least every `flush_s` seconds, so a killed recorder loses at most that
much (`ragno.record.mcap_io.recover` reads or repairs the file). SIGTERM finishes the file
(summary and index). See services/recorder/README.md and docs/recording.md.
"""

from __future__ import annotations

import itertools
import json
import os
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from google.protobuf.message import DecodeError
from ragno.services.recorder.derived import INPUTS as DERIVED_INPUTS
from ragno.services.recorder.derived import Deriver

from ragno.config import ConfigError, Settings, param
from ragno.msgs import MESSAGE_TYPES, Health
from ragno.msgs.keyspec import ROOT, all_keys
from ragno.msgs.stamps import time_ns
from ragno.record import mcap_io
from ragno.runtime.node import Node, NodeOptions
from ragno.runtime.service import entry


@dataclass
class RecorderSettings(Settings):
    out: str = param("", help="output file (default runs/<timestamp>/session.mcap)")
    keys: str = param(
        "",
        help="key expressions to record, comma separated, absolute "
        "(ragno/...) or relative to ragno/<robot>/ (default: everything, **)",
    )
    flush_s: float = param(
        1.0, min=0.05, max=10.0, help="close a chunk at least this often: the most a crash loses"
    )
    chunk_mb: float = param(4.0, min=0.1, max=256.0, help="close a chunk at this size")
    compression: str = param("zstd", choices=("zstd", "lz4", "none"), help="chunk compression")
    derived: bool = param(True, help="also write /tf, /body_pose, /scene (for Foxglove, rerun)")
    derived_hz: float = param(
        50.0, min=0.0, max=1000.0, help="at most this rate per derived channel (0: every message)"
    )
    raw_unknown: bool = param(
        True,
        help="record keys the registry does not know as raw "
        "bytes on a schema-less channel (else skip them)",
    )
    max_queue: int = param(
        1_000_000,
        min=1000,
        max=100_000_000,
        help="messages waiting for the writer before new ones are dropped",
    )


def default_out(now: float | None = None) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    return str(Path("runs") / stamp / "session.mcap")


def key_exprs(spec: str, robot: str) -> list[str]:
    """The subscriptions for --keys: absolute, or relative to ragno/<robot>/."""
    if not spec.strip():
        return [all_keys(robot)]
    out = []
    for part in (p.strip() for p in spec.split(",")):
        if part:
            out.append(part if part.startswith(f"{ROOT}/") else f"{ROOT}/{robot}/{part}")
    return out


class Recorder:
    """Queue + writer thread around an McapWriter. `on_sample` is the Zenoh callback."""

    def __init__(
        self,
        writer: mcap_io.McapWriter,
        *,
        flush_s: float = 1.0,
        derived: bool = True,
        derived_hz: float = 50.0,
        raw_unknown: bool = True,
        max_queue: int = 1_000_000,
        log=None,
        on_error=None,
    ):
        self.writer = writer
        self.flush_s = flush_s
        self.raw_unknown = raw_unknown
        self.max_queue = max_queue
        self.deriver = Deriver(derived_hz) if derived else None
        self.log = log
        self.on_error = on_error  # called (from the writer thread) if writing fails
        self._q: deque = deque()
        # itertools.count is atomic under the GIL; `x += 1` from several Zenoh threads is not.
        self._dropped = itertools.count()
        self.dropped = 0
        self.written = 0  # recorded messages (not counting derived ones)
        self.derived_written = 0
        self.malformed = 0  # registry keys whose bytes did not parse (still recorded)
        self.raw = 0  # messages on keys the registry does not know
        self.skipped = 0
        self.gaps = 0  # header.seq jumps: lost before they reached us (upstream)
        self.gaps_by_key: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.flushes = 0
        self._chan: dict[str, tuple[int, type | None, object] | None] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._rate = (time.monotonic(), 0, 0.0)  # (t, written, msgs/s)
        self.error: BaseException | None = None

    # -- the receive side: as little as possible ----------------------------------------
    def on_sample(self, sample) -> None:
        if len(self._q) >= self.max_queue:
            self.dropped = next(self._dropped) + 1
            return
        self._q.append((time.time_ns(), str(sample.key_expr), sample.payload.to_bytes()))

    def put(self, key: str, data: bytes, log_ns: int | None = None) -> None:
        """In-process feed (tests, bench): the same path as a Zenoh sample."""
        if len(self._q) >= self.max_queue:
            self.dropped = next(self._dropped) + 1
            return
        self._q.append((time.time_ns() if log_ns is None else log_ns, key, data))

    @property
    def queued(self) -> int:
        return len(self._q)

    # -- the writer thread ------------------------------------------------------------
    def start(self) -> Recorder:
        self._thread = threading.Thread(target=self._run, name="recorder-writer", daemon=True)
        self._thread.start()
        return self

    def _channel(self, key: str):
        """(channel id, message class or None for raw, KeySpec if derived channels use it)."""
        spec = mcap_io.spec_for_key(key)
        if spec is None:
            if not self.raw_unknown:
                return None
            return self.writer.channel(key, None, {"key": key, "registry": ""}), None, None
        meta = {
            "key": key,
            "registry": spec.name,
            "rate_hz": f"{spec.rate_hz:g}",
            "producer": spec.producer,
            "reliability": spec.qos.reliability,
        }
        derive = self.deriver is not None and any(spec is s for s in DERIVED_INPUTS)
        return (
            self.writer.channel(key, spec.type_name, meta),
            MESSAGE_TYPES[spec.type_name],
            spec if derive else None,
        )

    def _write(self, log_ns: int, key: str, data: bytes) -> None:
        ch = self._chan.get(key, False)
        if ch is False:
            ch = self._chan[key] = self._channel(key)
        if ch is None:
            self.skipped += 1
            return
        cid, cls, derive_spec = ch
        pub, seq, msg = log_ns, 0, None
        if cls is None:
            self.raw += 1
        else:
            msg = cls()
            try:
                msg.ParseFromString(data)
                st = time_ns(msg)
                if st is not None:
                    pub = st
                seq = mcap_io.seq_of(msg)
                if seq:
                    last = self._seq.get(key)
                    # A publisher that restarts counts from 1 again: only forward jumps.
                    if last is not None and seq > last + 1:
                        self.gaps += seq - last - 1
                        self.gaps_by_key[key] = self.gaps_by_key.get(key, 0) + seq - last - 1
                    self._seq[key] = seq
            except (DecodeError, RuntimeError, ValueError):
                # Recorded anyway: the file holds what was on the wire, even garbage.
                self.malformed += 1
                msg = None
        self.writer.write(cid, data, log_ns, pub, seq)
        self.written += 1
        if derive_spec is not None and msg is not None:
            try:
                for topic, dmsg in self.deriver.feed(derive_spec, msg, log_ns, pub):
                    self.writer.write_message(topic, dmsg, log_ns, pub)
                    self.derived_written += 1
            except Exception as exc:  # noqa: BLE001 - derived channels never stop recording
                if self.log:
                    self.log.warning("derived channels from %s failed: %s", key, exc)

    def _run(self) -> None:
        q, last_flush = self._q, time.monotonic()
        try:
            while True:
                try:
                    item = q.popleft()
                except IndexError:
                    if self._stop.is_set():
                        break
                    now = time.monotonic()
                    if now - last_flush >= self.flush_s:
                        self._flush()
                        last_flush = now
                    time.sleep(0.002)
                    continue
                self._write(*item)
                now = time.monotonic()
                if now - last_flush >= self.flush_s:  # busy: still a chunk a period
                    self._flush()
                    last_flush = now
        except BaseException as exc:  # noqa: BLE001 - reported by stop() and in health
            self.error = exc
            if self.log:
                self.log.exception("recorder writer failed")
            if self.on_error:
                self.on_error(exc)

    def _flush(self) -> None:
        self.writer.flush()
        self.flushes += 1
        t, n, _ = self._rate
        now = time.monotonic()
        self._rate = (now, self.written, (self.written - n) / max(now - t, 1e-6))

    @property
    def rate(self) -> float:
        return self._rate[2]

    def stop(self, summary: dict[str, str] | None = None, timeout: float = 30.0) -> None:
        """Write what is queued, then the summary and index; the file is complete after this."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        meta = {
            "messages": self.written,
            "derived": self.derived_written,
            "dropped": self.dropped,
            "malformed": self.malformed,
            "raw": self.raw,
            "seq_gaps": self.gaps,
            "seq_gaps_by_key": json.dumps(self.gaps_by_key),
            "left_in_queue": len(self._q),
        }
        try:
            self.writer.add_metadata("ragno.recorder.end", {**meta, **(summary or {})})
            self.writer.finish()
        except Exception as exc:  # noqa: BLE001 - e.g. disk full: what was flushed stays
            self.error = self.error or exc
            if self.log:
                self.log.error(
                    "could not finish the file (%s); McapScan/recover read what was written", exc
                )


def _declare(node: Node, expr: str, callback):
    """A raw subscriber on the Node's session, undeclared when the Node closes.

    Node.subscribe decodes and validates; a recorder wants the bytes as they came.
    """
    return node.raw_subscriber(expr, callback)


def main(cfg: RecorderSettings, opts: NodeOptions) -> int:
    out = cfg.out or default_out()
    if os.path.exists(out):
        raise ConfigError(f"output file {out} exists; choose another --out")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    exprs = key_exprs(cfg.keys, opts.robot)
    with Node("recorder", opts, params=cfg) as node:

        def on_params(_new) -> None:
            raise ConfigError("recorder parameters are fixed while recording; restart it")

        node.on_params(on_params)
        writer = mcap_io.McapWriter(
            out,
            chunk_size=int(cfg.chunk_mb * 1024 * 1024),
            compression=cfg.compression,
            library=f"{mcap_io.LIBRARY} ragno-recorder",
        )
        started = time.time()
        writer.add_metadata(
            "ragno.recording",
            {
                "robot": opts.robot,
                "keys": ",".join(exprs),
                "started_unix": f"{started:.3f}",
                "host": os.uname().nodename,
                "clock": "log_time = receive time (wall, ns); publish_time = header.stamp "
                "(stack clock: sim time in simulation, wall time on hardware)",
            },
        )

        def on_error(exc: BaseException) -> None:
            # A recorder that cannot write is of no use: say so and stop (exit 1).
            node.set_health(Health.STATE_ERROR, f"writing {out} failed: {exc}")
            node.stop()

        rec = Recorder(
            writer,
            flush_s=cfg.flush_s,
            derived=cfg.derived,
            derived_hz=cfg.derived_hz,
            raw_unknown=cfg.raw_unknown,
            max_queue=cfg.max_queue,
            log=node.log,
            on_error=on_error,
        ).start()
        for name, fn in (
            ("messages", lambda: rec.written),
            ("messages_per_s", lambda: rec.rate),
            ("bytes", lambda: writer.bytes_written),
            ("dropped", lambda: rec.dropped),
            ("queued", lambda: rec.queued),
            ("malformed", lambda: rec.malformed),
            ("raw", lambda: rec.raw),
            ("derived", lambda: rec.derived_written),
            ("seq_gaps", lambda: rec.gaps),
        ):
            node.add_stat(name, fn)
        subs = []
        try:
            subs = [_declare(node, e, rec.on_sample) for e in _without_overlaps(exprs)]
            node.log.info("recording %s to %s", ", ".join(exprs), out)
            node.spin()
        finally:
            for sub in subs:  # nothing new arrives while the queue drains
                try:
                    sub.undeclare()
                except Exception:  # noqa: BLE001
                    pass
            rec.stop({"stopped_unix": f"{time.time():.3f}"})
        took = time.time() - started
        node.log.info(
            "recorded %d messages (%d derived, %d dropped, %d malformed, %d lost "
            "upstream by seq) in %.1f s, %.1f MB to %s",
            rec.written,
            rec.derived_written,
            rec.dropped,
            rec.malformed,
            rec.gaps,
            took,
            writer.bytes_written / 1e6,
            out,
        )
        if rec.error is not None:
            return 1
    return 0


def _without_overlaps(exprs: list[str]) -> list[str]:
    """Drop expressions another one includes, so no message is recorded twice."""
    import zenoh

    kes = [zenoh.KeyExpr(e) for e in dict.fromkeys(exprs)]
    return [
        str(k)
        for i, k in enumerate(kes)
        if not any(
            j != i and o.includes(k) and not (k.includes(o) and j > i) for j, o in enumerate(kes)
        )
    ]


register, run = entry("recorder", RecorderSettings, main)
