"""The Foxglove WebSocket server: capabilities, the client-publish listener, the stack clock.

`start()` serves the channels of one foxglove.Context on host:port (the Foxglove SDK's
server: subprotocols foxglove.sdk.v1 and .v1.1; it refuses the older
foxglove.websocket.v1, so the app must be a current one), with
Capability.Time so the app's clock is the stack's (sim time in simulation, wall time on
hardware), and Capability.ClientPublish (JSON) when teleop is on: the listener hands the
client's channels and messages to ragno.services.foxglove.teleop.Teleop.
"""

from __future__ import annotations

import threading
import time

import foxglove
from foxglove.websocket import Capability, ServerListener, WebSocketServer

from ragno.config import ConfigError

CLOCK_STALE_S = 2.0  # wall seconds without sim/clock before the stack clock is wall time


class StackClock:
    """The stack's time: the last sim/clock (sim time) while it comes, else wall time."""

    def __init__(self):
        self._lock = threading.Lock()
        self._sim: tuple[float, float] | None = None  # (sim time s, monotonic when seen)

    def on_clock(self, msg) -> None:
        with self._lock:
            self._sim = (msg.sim_time, time.monotonic())

    def now(self) -> float:
        with self._lock:
            sim = self._sim
        if sim is not None and time.monotonic() - sim[1] < CLOCK_STALE_S:
            return sim[0]
        return time.time()

    def now_ns(self) -> int:
        return int(self.now() * 1e9)


class ClientStatus:
    """A warning in the service's log and on the clients' screens (the app shows status)."""

    def __init__(self, log):
        self.log = log
        self.server: WebSocketServer | None = None

    def warn(self, text: str) -> None:
        self.log.warning("%s", text)
        if self.server is not None:
            self.server.publish_status(text, foxglove.StatusLevel.Warning)


class Listener(ServerListener):
    """Client publishing -> teleop (the other ServerListener callbacks do nothing)."""

    def __init__(self, teleop):
        self.teleop = teleop

    def on_client_advertise(self, client, channel) -> None:
        self.teleop.advertise(
            client.id, channel.id, channel.topic, channel.schema_name, channel.encoding
        )

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        self.teleop.message(client.id, client_channel_id, data)

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        self.teleop.unadvertise(client.id, client_channel_id)


def start(
    context: foxglove.Context, host: str, port: int, name: str, teleop=None
) -> WebSocketServer:
    """Serve `context` on host:port; ConfigError naming the address if it cannot."""
    caps = [Capability.Time]
    if teleop is not None:
        caps.append(Capability.ClientPublish)
    try:
        return foxglove.start_server(
            name=name,
            host=host,
            port=port,
            capabilities=caps,
            supported_encodings=["json"] if teleop is not None else None,
            server_listener=Listener(teleop) if teleop is not None else None,
            context=context,
        )
    except RuntimeError as exc:
        raise ConfigError(f"cannot serve Foxglove on {host}:{port}: {exc}") from None
