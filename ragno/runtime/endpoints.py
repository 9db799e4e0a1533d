"""The Node's endpoints: typed publisher, queued inbox, Zenoh-side ring, latest-value holder."""

from __future__ import annotations

import collections
import threading
import time
from typing import TYPE_CHECKING, Any

import zenoh

from ragno.msgs import keys
from ragno.msgs.keyspec import KeySpec, QoS
from ragno.runtime import codec

if TYPE_CHECKING:
    from ragno.runtime.node import Node

_PRIORITY = {
    n.lower(): getattr(zenoh.Priority, n)
    for n in (
        "REAL_TIME",
        "INTERACTIVE_HIGH",
        "INTERACTIVE_LOW",
        "DATA_HIGH",
        "DATA",
        "DATA_LOW",
        "BACKGROUND",
    )
}


def _qos_kwargs(q: QoS) -> dict[str, Any]:
    return {
        "priority": _PRIORITY[q.priority],
        "congestion_control": zenoh.CongestionControl.BLOCK
        if q.congestion == "block"
        else zenoh.CongestionControl.DROP,
        "express": q.express,
        "reliability": zenoh.Reliability.RELIABLE
        if q.reliability == "reliable"
        else zenoh.Reliability.BEST_EFFORT,
    }


class Publisher:
    """Typed publisher of one key: validates, stamps header.seq and header.stamp."""

    def __init__(self, node: Node, spec: KeySpec, key: str, validate: bool = True):
        self.spec, self.key, self._node = spec, key, node
        self.validate = validate
        self._pub = node.session.declare_publisher(key, **_qos_kwargs(spec.qos))
        self._cls = codec.message_class(spec.type_name)
        self.seq = 0
        self.sent = 0
        # The first message a service publishes means it is running: announce it.
        self.announces = spec not in (keys.HEALTH, keys.LOG)

    def put(self, msg, stamp: float | None = None) -> None:
        if not isinstance(msg, self._cls):
            raise TypeError(
                f"{self.key} carries {self.spec.type_name}, not {type(msg).DESCRIPTOR.full_name}"
            )
        self.seq += 1
        t = self._node.now() if stamp is None else stamp
        header = getattr(msg, "header", None)
        if header is not None and not isinstance(header, (int, float, str)):
            header.seq = self.seq
            if not header.HasField("stamp"):
                header.stamp.FromNanoseconds(int(t * 1e9))
        elif hasattr(msg, "timestamp") and not msg.HasField("timestamp"):
            msg.timestamp.FromNanoseconds(int(t * 1e9))
        self._pub.put(codec.encode(msg) if self.validate else msg.SerializeToString())
        self.sent += 1
        if self.announces and self._node._token is None:
            self._node.ready()

    def put_bytes(self, payload: bytes) -> None:
        """Put a message its producer encoded itself (a hot path building wire bytes with
        `ragno.runtime.wire`, header.seq = `self.seq + 1`): counted like `put`, never validated
        here, so the producer's tests must show its bytes decode through `codec`."""
        self.seq += 1
        self._pub.put(payload)
        self.sent += 1
        if self.announces and self._node._token is None:
            self._node.ready()

    def undeclare(self) -> None:
        self._pub.undeclare()


class Inbox:
    """Messages of one key queued as bytes by the Zenoh thread and decoded by the reader.

    For a loop that takes its inputs at its own pace (the simulator's tick): the Zenoh
    callback only appends the payload (no decoding while it holds the GIL the loop
    needs), and `get`/`drain` decode and validate in the reader's thread, counting
    rejects per key like `Node.subscribe`. Nothing is dropped; `maxlen` bounds memory
    against a flooding publisher (past it the oldest are dropped).
    """

    def __init__(self, node: Node, spec: KeySpec, maxlen: int = 10000):
        self._node, self.spec, self.maxlen = node, spec, maxlen
        self._q: collections.deque = collections.deque()
        self._ready = threading.Condition(threading.Lock())

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        try:
            codec.check_size(self.spec, len(sample.payload), str(sample.key_expr))
        except codec.MessageError as exc:  # never queued: maxlen of them would be gigabytes
            self._node._reject(str(sample.key_expr), exc)
            return
        item = (sample.payload.to_bytes(), str(sample.key_expr))
        with self._ready:
            if len(self._q) >= self.maxlen:
                self._q.popleft()
            self._q.append(item)
            self._ready.notify()

    def _decode(self, item):
        payload, key = item
        try:
            return codec.decode(self.spec, payload, key=key)
        except codec.MessageError as exc:
            self._node._reject(key, exc)
            return None

    def drain(self) -> list:
        """Every valid message received since the last call, in arrival order."""
        out = []
        q = self._q
        while q:
            msg = self._decode(q.popleft())  # deque.popleft is atomic
            if msg is not None:
                out.append(msg)
        return out

    def get(self, timeout: float | None = None):
        """The next valid message, waiting up to `timeout` s; None if none came."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            with self._ready:
                while not self._q:
                    left = None if deadline is None else deadline - time.monotonic()
                    if left is not None and left <= 0:
                        return None
                    self._ready.wait(left)
                item = self._q.popleft()
            msg = self._decode(item)
            if msg is not None:
                return msg

    def __len__(self) -> int:
        return len(self._q)


class Ring:
    """The newest messages of one key, kept in a ring by Zenoh itself and decoded by the reader.

    For a command key a flood may hit: no Python runs when a message arrives (the ring is
    Zenoh's, on its Rust side), so a flood of any rate costs the reader's loop at most
    `capacity` decodes per `drain()`, never the GIL per message the loop needs for its
    control period. Past `capacity` unread messages Zenoh drops the oldest: the capacity
    is far above what a legitimate sender queues between two reads (a lockstep timeline
    sent ahead of its ticks).
    """

    def __init__(self, node: Node, spec: KeySpec, key: str, capacity: int):
        self._node, self.spec, self.capacity = node, spec, capacity
        self.taken = 0  # messages read off the ring (valid or not)
        # drains that found the ring full: Zenoh may have dropped older messages then (a
        # flood, or a reader that stalled), which the health shows rather than hides
        self.full = 0
        self.sub = node.session.declare_subscriber(key, zenoh.handlers.RingChannel(capacity))

    def drain(self) -> list:
        """Every valid message in the ring, oldest first (rejects counted per key)."""
        out, read = [], 0
        while (sample := self.sub.try_recv()) is not None:
            read += 1
            if sample.kind != zenoh.SampleKind.PUT:
                continue
            self.taken += 1
            key = str(sample.key_expr)
            try:
                codec.check_size(self.spec, len(sample.payload), key)
                out.append(codec.decode(self.spec, sample.payload.to_bytes(), key=key))
            except codec.MessageError as exc:
                self._node._reject(key, exc)
            if read == self.capacity:
                self.full += 1
                break  # what arrives meanwhile waits for the next drain: the loop's period
        return out


class Latest:
    """The last valid message of a key and when it arrived (monotonic seconds)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._msg = None
        self.received_at = 0.0
        self.count = 0
        self._event = threading.Event()

    def set(self, msg) -> None:
        with self._lock:
            self._msg, self.received_at = msg, time.monotonic()
            self.count += 1
        self._event.set()

    def get(self, max_age: float | None = None):
        with self._lock:
            if self._msg is None:
                return None
            if max_age is not None and time.monotonic() - self.received_at > max_age:
                return None
            return self._msg

    def wait(self, timeout: float) -> bool:
        return self._event.wait(timeout)

    def age(self) -> float:
        return float("inf") if self._msg is None else time.monotonic() - self.received_at
