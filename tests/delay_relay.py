"""A TCP relay that delays every byte by a fixed time each way: the 50 ms of a slow link
where the kernel has no sch_netem. `python delay_relay.py LISTEN_PORT HOST:PORT DELAY_MS`
(prints "ready" once it listens; order and bytes kept, only later)."""

from __future__ import annotations

import asyncio
import sys
import time


async def _pump(reader, writer, delay: float) -> None:
    """Copy reader to writer, each chunk written `delay` s after it was read."""
    queue: asyncio.Queue = asyncio.Queue()

    async def later() -> None:
        while (item := await queue.get()) is not None:
            due, data = item
            await asyncio.sleep(max(0.0, due - time.monotonic()))
            writer.write(data)
            await writer.drain()
        writer.close()

    sender = asyncio.create_task(later())
    while data := await reader.read(65536):
        queue.put_nowait((time.monotonic() + delay, data))
    queue.put_nowait(None)
    await sender


async def main(port: int, upstream: str, delay_ms: float) -> None:
    host, up_port = upstream.rsplit(":", 1)
    delay = delay_ms / 1000.0

    async def on_client(reader, writer) -> None:
        up_reader, up_writer = await asyncio.open_connection(host, int(up_port))
        await asyncio.gather(
            _pump(reader, up_writer, delay),
            _pump(up_reader, writer, delay),
            return_exceptions=True,
        )

    server = await asyncio.start_server(on_client, "127.0.0.1", port)
    print("ready", flush=True)
    async with server:
        await server.serve_forever()


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1]), sys.argv[2], float(sys.argv[3])))
