"""A node's parameter queryable: get returns them as JSON, a JSON payload sets them, checked."""

from __future__ import annotations

import json
from collections.abc import Callable

import zenoh

from ragno.config import ConfigError, Settings


class ParamsQueryable:
    """The Node's parameters on its queryable (a part of Node: `params`, `_on_params`,
    `service` and `log` are the Node's)."""

    def on_params(self, fn: Callable[[Settings], None]) -> None:
        """Call `fn(new_config)` when a validated parameter change arrives (before it applies)."""
        self._on_params = fn

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            if payload:
                if self.params is None:
                    raise ConfigError(f"{self.service} has no settable parameters")
                try:
                    changes = json.loads(payload)
                except json.JSONDecodeError as exc:
                    raise ConfigError(f"parameters must be a JSON object ({exc})") from None
                if not isinstance(changes, dict):
                    raise ConfigError("parameters must be a JSON object")
                new = self.params.updated(changes, source=f"{self.service} params")
                if self._on_params:
                    self._on_params(new)
                self.params = new
                self.log.info("%s parameters set: %s", self.service, changes)
            body = {
                "service": self.service,
                "params": self.params.to_dict() if self.params is not None else {},
            }
            query.reply(query.key_expr, json.dumps(body))
        except (ConfigError, ValueError) as exc:
            query.reply_err(json.dumps({"error": str(exc)}))
        except Exception as exc:  # noqa: BLE001
            self.log.exception("parameter query failed")
            query.reply_err(json.dumps({"error": f"internal error: {exc}"}))
