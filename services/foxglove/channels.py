"""Zenoh keys -> Foxglove channels: one channel per key, its protobuf schema embedded.

A key's channel is made on its first sample (topic = the Zenoh key, schema = the
registry's type as a FileDescriptorSet of the type and its imports, as the recorder
embeds it), so the Foxglove app decodes ragno.* types from the schema alone and shows
foxglove.* types (CompressedImage, Log, ...) in their panels. The bytes go on as they
came, unparsed, and only to channels a client subscribes to. The log time is the
receive time on the stack's clock (sim time in simulation, to the last sim/clock; wall
time on hardware): the clock the server tells the app and the derived transforms'
stamps are on, so the panels agree, whichever clock a service stamps its health and log
with. Keys the registry does not know are skipped and counted.

The derived channels (/tf, /body_pose, /scene, ragno.view.foxglove_scene) are computed on
a worker thread, never in a Zenoh callback: the geometry costs ~1 ms a joint state.
"""

from __future__ import annotations

import collections
import itertools
import threading
import time
from collections.abc import Callable

import foxglove
import zenoh
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.message import DecodeError

from ragno.config import ConfigError
from ragno.msgs import MESSAGE_TYPES, FrameTransforms, PoseInFrame
from ragno.msgs.keyspec import ROOT, all_keys
from ragno.msgs.stamps import time_ns
from ragno.record import mcap_io
from ragno.view.foxglove_scene import BODY_POSE, SCENE, TF, Deriver
from ragno.view.foxglove_scene import INPUTS as DERIVED_INPUTS

PROTOBUF = "protobuf"
DERIVED_QUEUE = 64  # inputs waiting for the worker; the oldest go first when it lags
WORKER_WAIT_S = 0.05  # the worker's wait for an input: short enough to stop promptly
DERIVED_TYPES = {TF: FrameTransforms, BODY_POSE: PoseInFrame, SCENE: SceneUpdate}


def protobuf_schema(type_name: str, cls=None) -> foxglove.Schema:
    """A Foxglove schema of a protobuf type: its name and FileDescriptorSet."""
    return foxglove.Schema(
        name=type_name, encoding=PROTOBUF, data=mcap_io.file_descriptor_set(cls or type_name)
    )


def key_exprs(spec: str, robot: str) -> list[str]:
    """The subscriptions for --keys: absolute, or relative to ragno/<robot>/; an expression
    another one includes is dropped, so no message goes to a client twice."""
    parts = [p.strip() for p in spec.split(",") if p.strip()]
    if not parts:
        return [all_keys(robot)]
    full = [p if p.startswith(f"{ROOT}/") else f"{ROOT}/{robot}/{p}" for p in parts]
    try:
        kes = [zenoh.KeyExpr(e) for e in dict.fromkeys(full)]
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own error type
        raise ConfigError(f"--keys {spec!r}: {exc}") from None
    return [
        str(k)
        for i, k in enumerate(kes)
        if not any(
            j != i and o.includes(k) and (not k.includes(o) or j < i) for j, o in enumerate(kes)
        )
    ]


class Channels:
    """The Zenoh callback side: `on_sample` forwards bytes to the key's channel."""

    def __init__(
        self,
        context: foxglove.Context,
        clock_ns: Callable[[], int] = time.time_ns,
        derived_hz: float | None = 30.0,
        log=None,
    ):
        self.context, self.clock_ns, self.log = context, clock_ns, log
        self._lock = threading.Lock()  # channel creation from several Zenoh threads
        self._by_key: dict[str, tuple[foxglove.Channel, type | None, object] | None] = {}
        # Zenoh calls back from several threads: itertools.count is atomic, `x += 1` is not.
        self._counts = {n: itertools.count(1) for n in ("forwarded", "unknown", "malformed")}
        self.forwarded = self.unknown = self.malformed = 0
        self.deriver = Deriver(derived_hz) if derived_hz is not None else None
        # Declared from the start, so the app sees /tf and /scene before the robot moves.
        self._derived = (
            {t: self._derived_channel(t, c) for t, c in DERIVED_TYPES.items()}
            if self.deriver is not None
            else {}
        )
        self._queue: collections.deque = collections.deque(maxlen=DERIVED_QUEUE)
        self._ready = threading.Event()
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self.derived_sent = 0

    # -- channels ---------------------------------------------------------------------
    def _channel_for(self, key: str):
        entry = self._by_key.get(key, False)
        if entry is not False:
            return entry
        with self._lock:
            entry = self._by_key.get(key, False)
            if entry is False:
                entry = self._by_key[key] = self._make(key)
        return entry

    def _make(self, key: str):
        spec = mcap_io.spec_for_key(key)
        if spec is None:
            return None
        ch = foxglove.Channel(
            key,
            schema=protobuf_schema(spec.type_name),
            message_encoding=PROTOBUF,
            context=self.context,
            metadata={"registry": spec.name, "rate_hz": f"{spec.rate_hz:g}"},
        )
        derive = self.deriver is not None and any(spec is s for s in DERIVED_INPUTS)
        return ch, MESSAGE_TYPES[spec.type_name], spec if derive else None

    # -- the Zenoh callback ---------------------------------------------------------
    def on_sample(self, sample) -> None:
        self.forward(str(sample.key_expr), sample.payload.to_bytes())

    def forward(self, key: str, data: bytes) -> None:
        entry = self._channel_for(key)
        if entry is None:
            self.unknown = next(self._counts["unknown"])
            return
        ch, cls, derive_spec = entry
        now = self.clock_ns()
        if ch.has_sinks():
            ch.log(data, log_time=now)
            self.forwarded = next(self._counts["forwarded"])
        if derive_spec is None or not self._derived_wanted():
            return
        msg = cls()
        try:
            msg.ParseFromString(data)
        except (DecodeError, RuntimeError, ValueError):
            self.malformed = next(self._counts["malformed"])  # nothing to derive from
            return
        stamp = time_ns(msg)
        self._queue.append((derive_spec, msg, now if stamp is None else stamp, now))
        self._ready.set()

    # -- derived channels -------------------------------------------------------------
    def _derived_channel(self, topic: str, cls) -> foxglove.Channel:
        return foxglove.Channel(
            topic,
            schema=protobuf_schema(cls.DESCRIPTOR.full_name, cls),
            message_encoding=PROTOBUF,
            context=self.context,
            metadata={"derived": "ragno.view.foxglove_scene"},
        )

    def _derived_wanted(self) -> bool:
        return any(ch.has_sinks() for ch in self._derived.values())

    def start(self) -> Channels:
        if self.deriver is not None:
            self._worker = threading.Thread(target=self._run, name="foxglove-derived", daemon=True)
            self._worker.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._ready.set()
        if self._worker is not None:
            self._worker.join(2.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                spec, msg, stamp, log_time = self._queue.popleft()
            except IndexError:
                self._ready.wait(WORKER_WAIT_S)
                self._ready.clear()
                continue
            try:
                out = self.deriver.feed(spec, msg, time.time_ns(), stamp)
            except Exception as exc:  # noqa: BLE001 - a bad input never stops the server
                if self.log:
                    self.log.warning("derived channels from %s failed: %s", spec.name, exc)
                continue
            for topic, dmsg in out:
                self._derived[topic].log(dmsg.SerializeToString(), log_time=log_time)
                self.derived_sent += 1
