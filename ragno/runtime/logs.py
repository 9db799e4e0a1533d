"""One log format for every service (stderr), and a node's records mirrored on its log key."""

from __future__ import annotations

import logging
import os
import sys
import threading
from typing import TYPE_CHECKING

from ragno.msgs import Log

if TYPE_CHECKING:
    from ragno.runtime.node import Node

_LOG_LEVEL = {
    logging.DEBUG: 1,
    logging.INFO: 2,
    logging.WARNING: 3,
    logging.ERROR: 4,
    logging.CRITICAL: 5,
}


class ZenohLogHandler(logging.Handler):
    """A node's log records (INFO and up) put on its log key as foxglove.Log."""

    def __init__(self, node: Node):
        super().__init__(logging.INFO)
        self.node = node
        self._busy = threading.local()

    def emit(self, record: logging.LogRecord) -> None:
        if getattr(self._busy, "on", False) or self.node._log_pub is None:
            return
        self._busy.on = True
        try:
            msg = Log(
                level=_LOG_LEVEL.get(record.levelno, 2),
                message=record.getMessage(),
                name=self.node.service,
                file=record.pathname,
                line=record.lineno,
            )
            self.node._log_pub.put(msg)
        except Exception:  # noqa: BLE001 - logging must never take a service down
            pass
        finally:
            self._busy.on = False


_LOGGING_READY = False


def setup_logging(level: str | None = None) -> None:
    """One log format for every service (stderr; the launcher prefixes service names)."""
    global _LOGGING_READY
    if _LOGGING_READY:
        return
    _LOGGING_READY = True
    logging.basicConfig(
        level=getattr(
            logging, (level or os.environ.get("RAGNO_LOG", "INFO")).upper(), logging.INFO
        ),
        format="%(asctime)s.%(msecs)03d %(levelname)-5s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stderr,
    )
