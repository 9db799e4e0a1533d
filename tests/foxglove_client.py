"""A Foxglove WebSocket client for the tests and the bench: what the Foxglove app does on the wire.

Speaks the Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1, the SDK's) with the
`websockets` package: reads serverInfo and advertise, subscribes to channels, receives
message data (binary opcode 1) and time (opcode 2), advertises client channels and
publishes on them (client message data, opcode 1).
"""

from __future__ import annotations

import base64
import json
import struct
import threading
import time

from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA = 1
OP_TIME = 2
CLIENT_OP_MESSAGE_DATA = 1


class FoxgloveClient:
    """One connection; a reader thread keeps channels, messages and the server's time."""

    def __init__(self, url: str, timeout: float = 10.0):
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=2.0, legacy=True)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        self.lock = threading.Lock()
        self.server_info: dict | None = None
        self.channels: dict[int, dict] = {}  # channel id -> advertised channel
        self.messages: dict[str, list[tuple[float, int, bytes]]] = {}  # topic -> (t, log, data)
        self.server_time_ns: int | None = None
        self.statuses: list[dict] = []
        self._subs: dict[int, str] = {}  # subscription id -> topic
        self._next_sub = 1
        self._next_client_channel = 1
        self.on_message = None  # optional callback(topic, recv_time, log_time, data)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    # -- reading ----------------------------------------------------------------------
    def _read(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, bytes):
                    self._binary(frame)
                else:
                    self._text(json.loads(frame))
        except Exception:  # noqa: BLE001 - the connection closed: the reader ends
            pass

    def _binary(self, frame: bytes) -> None:
        t = time.perf_counter()
        if frame[0] == OP_MESSAGE_DATA:
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            data = frame[13:]
            topic = self._subs.get(sub_id, "")
            if self.on_message is not None:
                self.on_message(topic, t, log_time, data)
            with self.lock:
                self.messages.setdefault(topic, []).append((t, log_time, data))
        elif frame[0] == OP_TIME:
            (self.server_time_ns,) = struct.unpack_from("<Q", frame, 1)

    def _text(self, msg: dict) -> None:
        op = msg.get("op")
        with self.lock:
            if op == "serverInfo":
                self.server_info = msg
            elif op == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["id"]] = ch
            elif op == "unadvertise":
                for cid in msg["channelIds"]:
                    self.channels.pop(cid, None)
            elif op == "status":
                self.statuses.append(msg)

    # -- asking -----------------------------------------------------------------------
    def channel(self, topic: str) -> dict | None:
        with self.lock:
            return next((c for c in self.channels.values() if c["topic"] == topic), None)

    def topics(self) -> set[str]:
        with self.lock:
            return {c["topic"] for c in self.channels.values()}

    def subscribe(self, topic: str) -> int:
        ch = self.channel(topic)
        if ch is None:
            raise KeyError(f"{topic} is not advertised")
        sub_id = self._next_sub
        self._next_sub += 1
        self._subs[sub_id] = topic
        self.ws.send(
            json.dumps(
                {"op": "subscribe", "subscriptions": [{"id": sub_id, "channelId": ch["id"]}]}
            )
        )
        return sub_id

    def received(self, topic: str) -> list[tuple[float, int, bytes]]:
        with self.lock:
            return list(self.messages.get(topic, []))

    def advertise(self, topic: str, schema_name: str, encoding: str = "json") -> int:
        cid = self._next_client_channel
        self._next_client_channel += 1
        ch = {"id": cid, "topic": topic, "encoding": encoding, "schemaName": schema_name}
        self.ws.send(json.dumps({"op": "advertise", "channels": [ch]}))
        return cid

    def unadvertise(self, channel_id: int) -> None:
        self.ws.send(json.dumps({"op": "unadvertise", "channelIds": [channel_id]}))

    def publish(self, channel_id: int, payload: bytes) -> None:
        self.ws.send(struct.pack("<BI", CLIENT_OP_MESSAGE_DATA, channel_id) + payload)

    def close(self) -> None:
        self.ws.close()
        self._reader.join(2.0)


def schema_bytes(channel: dict) -> bytes:
    """The schema of an advertised protobuf channel (base64 in the advertisement)."""
    return base64.b64decode(channel["schema"])


def twist(vx: float = 0.0, vy: float = 0.0, wz: float = 0.0) -> bytes:
    """A geometry_msgs/Twist in JSON, as the Foxglove Teleop panel sends it."""
    msg = {"linear": {"x": vx, "y": vy, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": wz}}
    return json.dumps(msg).encode()
