"""The page's commands: each JSON message checked, then run by the operator or the short steps.

Every command answers at once with {"type": "ack", ...} or {"type": "error", "error":
...}; a prediction or a short step runs on a worker thread and its result goes to every
page ("prediction", "step_result"), so an e-stop sent meanwhile is never queued behind it.
"""

from __future__ import annotations

import logging
from concurrent.futures import ThreadPoolExecutor

from ragno.services.console.operator import Client, CommandError, Operator, twist, waypoints
from ragno.services.console.shortstep import ShortSteps
from ragno.services.console.steps import StepError, parse_step

log = logging.getLogger("ragno.console")


class Commands:
    """Dispatches one page's message; `handle` is the web server's handler."""

    def __init__(self, operator: Operator, steps: ShortSteps, publish):
        self.op, self.steps, self.publish = operator, steps, publish
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="console-step")
        self._table = {
            "take": lambda c, m: self.op.take(c),
            "release": lambda c, m: self.op.release(c),
            "drive": lambda c, m: self.op.drive(c, twist(m)),
            "stop": lambda c, m: self.op.stop(c),
            "estop": lambda c, m: self.op.estop(c),
            "resume": lambda c, m: self.op.resume(c),
            "path": lambda c, m: self.op.start_path(c, waypoints(m)),
            "preview": self._preview,
            "send": self._send,
        }

    def handle(self, client: Client, msg: dict) -> dict | None:
        kind = msg["type"]
        fn = self._table.get(kind)
        if fn is None:
            return {
                "type": "error",
                "error": f"unknown command {kind!r}; known: {', '.join(self._table)}",
            }
        try:
            fn(client, msg)
        except (CommandError, StepError) as exc:
            return {"type": "error", "cmd": kind, "error": str(exc)}
        return None if kind == "drive" else {"type": "ack", "cmd": kind}

    def _preview(self, client: Client, msg: dict) -> None:
        step = parse_step(msg.get("step"))
        self._worker.submit(self._job, "preview", lambda: self.steps.predict(step))

    def _send(self, client: Client, msg: dict) -> None:
        step = parse_step(msg.get("step"))
        self.op.require(client)
        if self.steps.running:
            raise CommandError("a short step is running")
        self._worker.submit(self._job, "send", lambda: self.steps.send(client, step))

    def _job(self, what: str, fn) -> None:
        try:
            fn()
        except CommandError as exc:
            self.publish({"type": "error", "cmd": what, "error": str(exc)})
        except Exception as exc:  # noqa: BLE001 - a failed prediction must not kill the console
            log.exception("short step %s failed", what)
            self.publish({"type": "error", "cmd": what, "error": f"{what} failed: {exc}"})

    def close(self) -> None:
        self._worker.shutdown(wait=False, cancel_futures=True)
        self.steps.close()
