"""The recorder's queue and writer thread: raw samples in, MCAP channels and chunks out.

The receive side (`on_sample`, `put`) only stamps the receive time and appends the bytes
to a deque, so a Zenoh callback never waits for the disk. The writer thread looks the key
up in the registry (channel = the key, schema = its protobuf type), takes the publish time
from the message's stamp, counts header.seq gaps, adds the derived channels and closes a
chunk at least every `flush_s` seconds: a killed recorder loses at most that much.
"""

from __future__ import annotations

import itertools
import json
import threading
import time
from collections import deque

from google.protobuf.message import DecodeError

from ragno.msgs import MESSAGE_TYPES
from ragno.msgs.stamps import time_ns
from ragno.record import mcap_io
from ragno.view.foxglove_scene import INPUTS as DERIVED_INPUTS
from ragno.view.foxglove_scene import Deriver

IDLE_WAIT_S = 0.002  # the writer's nap on an empty queue: short against flush_s and 50 Hz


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

    def stats(self) -> dict:
        """The figures of health/recorder, by name."""
        return {
            "messages": lambda: self.written,
            "messages_per_s": lambda: self.rate,
            "bytes": lambda: self.writer.bytes_written,
            "dropped": lambda: self.dropped,
            "queued": lambda: self.queued,
            "malformed": lambda: self.malformed,
            "raw": lambda: self.raw,
            "derived": lambda: self.derived_written,
            "seq_gaps": lambda: self.gaps,
        }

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
        if cls is None:
            self.raw += 1
            msg, pub, seq = None, log_ns, 0
        else:
            msg, pub, seq = self._parse(key, cls, data, log_ns)
        self.writer.write(cid, data, log_ns, pub, seq)
        self.written += 1
        if derive_spec is not None and msg is not None:
            self._derive(key, derive_spec, msg, log_ns, pub)

    def _parse(self, key: str, cls: type, data: bytes, log_ns: int):
        """(message or None if malformed, publish time, seq): as much as the bytes give."""
        pub, seq, msg = log_ns, 0, cls()
        try:
            msg.ParseFromString(data)
            st = time_ns(msg)
            if st is not None:
                pub = st
            seq = mcap_io.seq_of(msg)
            if seq:
                self._count_gap(key, seq)
        except (DecodeError, RuntimeError, ValueError):
            # Recorded anyway: the file holds what was on the wire, even garbage.
            self.malformed += 1
            return None, pub, seq
        return msg, pub, seq

    def _count_gap(self, key: str, seq: int) -> None:
        last = self._seq.get(key)
        # A publisher that restarts counts from 1 again: only forward jumps.
        if last is not None and seq > last + 1:
            self.gaps += seq - last - 1
            self.gaps_by_key[key] = self.gaps_by_key.get(key, 0) + seq - last - 1
        self._seq[key] = seq

    def _derive(self, key: str, spec, msg, log_ns: int, pub: int) -> None:
        try:
            for topic, dmsg in self.deriver.feed(spec, msg, log_ns, pub):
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
                    last_flush = self._flush_due(last_flush)
                    time.sleep(IDLE_WAIT_S)
                    continue
                self._write(*item)
                last_flush = self._flush_due(last_flush)  # busy: still a chunk a period
        except BaseException as exc:  # noqa: BLE001 - reported by stop() and in health
            self.error = exc
            if self.log:
                self.log.exception("recorder writer failed")
            if self.on_error:
                self.on_error(exc)

    def _flush_due(self, last_flush: float) -> float:
        """Close the chunk if flush_s has passed since `last_flush`; the time of the last."""
        now = time.monotonic()
        if now - last_flush < self.flush_s:
            return last_flush
        self.writer.flush()
        t, n, _ = self._rate
        done = time.monotonic()
        self._rate = (done, self.written, (self.written - n) / max(done - t, 1e-6))
        return now

    @property
    def rate(self) -> float:
        """Messages written per second over the last chunk period."""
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
