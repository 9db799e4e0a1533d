"""The console's web server: the page's files over HTTP and one WebSocket per page, on `websockets`.

`websockets` (already a dependency of the stack) serves both: a plain GET is answered
from services/console/static/ by `process_request`, a GET of /ws becomes the page's
WebSocket. It runs its asyncio loop on a thread of its own; the rest of the console calls
`broadcast` and `send_frame` from any thread. Text messages are JSON both ways; camera
frames go to the page as binary messages: a 4-byte big-endian length, a JSON header,
then the JPEG bytes. A page that is still receiving the last frame skips the next one.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import struct
import threading
from collections.abc import Callable
from http import HTTPStatus
from pathlib import Path

from ragno.services.console.operator import Client
from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Response

log = logging.getLogger("ragno.console")
STATIC = Path(__file__).resolve().parent / "static"
TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript", ".css": "text/css"}
MAX_MESSAGE = 64 * 1024  # bytes a page may send in one message (a path is ~1 KiB)


def _static(path: str) -> Response | None:
    """The file for a GET of `path`, 404 for anything else (no directory walks)."""
    name = "index.html" if path in ("/", "/index.html") else path.lstrip("/")
    file = STATIC / name
    if "/" in name or file.suffix not in TYPES or not file.is_file():
        return None
    body = file.read_bytes()
    headers = Headers(
        [
            ("Content-Type", TYPES[file.suffix]),
            ("Content-Length", str(len(body))),
            ("Cache-Control", "no-cache"),
        ]
    )
    return Response(HTTPStatus.OK, "OK", headers, body)


class WebServer:
    """HTTP + WebSocket on host:port. `handler(client, message dict)` runs each command
    on the event loop: it must not block."""

    def __init__(
        self,
        host: str,
        port: int,
        handler: Callable[[Client, dict], dict | None],
        on_connect: Callable[[Client], dict],
        on_close: Callable[[Client], None],
    ):
        self.host, self.port = host, port
        self.handler, self.on_connect, self.on_close = handler, on_connect, on_close
        self.clients: dict[int, tuple[Client, ServerConnection]] = {}
        self._busy: set[int] = set()  # clients still receiving a frame
        self._ids = itertools.count(1)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._started = threading.Event()
        self._stop: asyncio.Future | None = None
        self.error: Exception | None = None
        self.frames_sent = 0
        self.frames_skipped = 0

    # ------------------------------------------------------------------ life cycle
    def start(self, timeout: float = 10.0) -> None:
        """Bind and serve on a thread; raises OSError if the port cannot be bound."""
        threading.Thread(target=self._run, name="console-web", daemon=True).start()
        if not self._started.wait(timeout):
            raise OSError(f"the web server did not start on {self.host}:{self.port}")
        if self.error is not None:
            raise self.error

    def _run(self) -> None:
        try:
            asyncio.run(self._serve())
        except Exception as exc:  # noqa: BLE001 - reported to start()
            self.error = exc
            self._started.set()

    async def _serve(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = self._loop.create_future()
        async with serve(
            self._session,
            self.host,
            self.port,
            process_request=self._http,
            max_size=MAX_MESSAGE,
            ping_interval=5,
            ping_timeout=5,
        ) as server:
            self.port = server.sockets[0].getsockname()[1]  # port 0: the one chosen
            self._started.set()
            await self._stop

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(
                lambda: self._stop.done() or self._stop.set_result(None)
            )

    # ------------------------------------------------------------------ HTTP
    def _http(self, connection: ServerConnection, request) -> Response | None:
        path = request.path.split("?", 1)[0]
        if path == "/ws":
            return None  # the WebSocket handshake goes on
        resp = _static(path)
        if resp is None:
            return connection.respond(HTTPStatus.NOT_FOUND, f"not found: {path}\n")
        return resp

    # ------------------------------------------------------------------ WebSocket
    async def _session(self, ws: ServerConnection) -> None:
        addr = ws.remote_address[0] if ws.remote_address else "?"
        client = Client(next(self._ids), str(addr))
        self.clients[client.id] = (client, ws)
        log.info("%s connected", client.name)
        try:
            await ws.send(json.dumps(self.on_connect(client)))
            async for raw in ws:
                reply = self._message(client, raw)
                if reply is not None:
                    await ws.send(json.dumps(reply))
        except ConnectionClosed:
            pass
        finally:
            self.clients.pop(client.id, None)
            self._busy.discard(client.id)
            log.info("%s disconnected", client.name)
            self.on_close(client)

    def _message(self, client: Client, raw) -> dict | None:
        if isinstance(raw, bytes):
            return {"type": "error", "error": "the console takes JSON text messages only"}
        try:
            msg = json.loads(raw)
        except json.JSONDecodeError as exc:
            return {"type": "error", "error": f"not JSON: {exc}"}
        if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
            return {"type": "error", "error": 'a message is a JSON object with a "type"'}
        if msg["type"] == "ping":  # answered here: the round trip measures the link alone
            return {"type": "pong", "t": msg.get("t")}
        # in the loop: a handler never blocks (predictions and steps run on a worker), and
        # a thread hop per drive command cost tens of ms under load
        return self.handler(client, msg)

    # ------------------------------------------------------------------ to the pages
    def broadcast(self, message: dict) -> None:
        """Send a JSON message to every page (from any thread)."""
        if self._loop is None:
            return
        text = json.dumps(message)
        for _, ws in list(self.clients.values()):
            asyncio.run_coroutine_threadsafe(self._send(ws, text), self._loop)

    async def _send(self, ws: ServerConnection, data) -> None:
        try:
            await ws.send(data)
        except ConnectionClosed:
            pass

    def send_frame(self, header: dict, jpeg: bytes) -> None:
        """A camera frame to every page not still busy with the last one (any thread)."""
        if self._loop is None or not self.clients:
            return
        head = json.dumps(header).encode()
        data = struct.pack(">I", len(head)) + head + jpeg
        for cid, (_, ws) in list(self.clients.items()):
            if cid in self._busy:
                self.frames_skipped += 1
                continue
            self._busy.add(cid)
            asyncio.run_coroutine_threadsafe(self._send_frame(cid, ws, data), self._loop)

    async def _send_frame(self, cid: int, ws: ServerConnection, data: bytes) -> None:
        try:
            await ws.send(data)
            self.frames_sent += 1
        except ConnectionClosed:
            pass
        finally:
            self._busy.discard(cid)
