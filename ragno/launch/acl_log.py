"""The router's access-control denials as log lines: who was refused what, on which key.

Zenoh reports each decision of its access control only as a TRACE record of the target
`zenoh::net::routing::interceptor::access_control`, naming the client by its Zenoh id
(the id's certificate common name is in the record that first evaluates a key). The
router turns those records on, for that target only, and reads Zenoh's log output (which
goes to stdout) through a pipe: a denial becomes one WARNING line naming the role, the message
and the key (then at most one line a second per role, message and key, with the count);
the other access-control records are dropped; everything else passes unchanged.
"""

from __future__ import annotations

import os
import re
import threading
import time

import zenoh

# Zenoh's own log: warnings and errors, and every access-control decision.
ZENOH_LOG = "warn,zenoh::net::routing::interceptor::access_control=trace"
TARGET = "zenoh::net::routing::interceptor"
REPEAT_S = 1.0  # at most one line a second for the same denial
# After "caching permissions for K", Zenoh evaluates each of the nine message kinds of
# the ACL on K; those lines are not messages.
BLOCK_LINES = 9
_THREAD = re.compile(r"ThreadId\((\d+)\)")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_WHO = re.compile(r"([0-9a-f]{8,32}) on \S*CertCommonName\(([^)]*)\)")
_DENIED = re.compile(r"([0-9a-f]{8,32}) is unauthorized to (.+?) \((ingress|egress)\) on (\S+)")


class DenialLog:
    """Start before the router's session opens; `denials` counts them by (role, what, key)."""

    def __init__(self, name: str = "ragno.launch.router"):
        self.name = name
        self.denials: dict[tuple[str, str, str], int] = {}
        self._roles: dict[str, str] = {}
        self._last: dict[tuple[str, str, str], float] = {}
        self._block: dict[str, int] = {}
        self._out = -1

    def start(self) -> DenialLog:
        read, write = os.pipe()
        self._out = os.dup(1)
        os.dup2(write, 1)
        os.close(write)
        threading.Thread(target=self._pump, args=(read,), daemon=True, name="acl-log").start()
        zenoh.init_log_from_env_or(ZENOH_LOG)
        return self

    def _pump(self, fd: int) -> None:
        with os.fdopen(fd, "rb", buffering=0) as pipe:
            pending = b""
            while chunk := pipe.read(65536):
                pending += chunk
                *lines, pending = pending.split(b"\n")
                for line in lines:
                    self.line(line.decode("utf-8", "replace"))

    def line(self, text: str) -> None:
        """One line of Zenoh's log: a denial, a dropped record, or passed on."""
        if TARGET not in text:
            self._write(text)
            return
        plain = _ANSI.sub("", text)
        thread = _THREAD.search(plain)
        t = thread.group(1) if thread else ""
        if "caching permissions for" in plain:
            self._block[t] = BLOCK_LINES  # the evaluation of every message kind follows
            return
        who = _WHO.search(plain)
        if who:
            self._roles[who.group(1)] = who.group(2)
        if self._block.get(t, 0) > 0 and " to " in plain:
            self._block[t] -= 1  # a permission cached, not a message refused
            return
        denied = _DENIED.search(plain)
        if denied:
            zid, what, _flow, key = denied.groups()
            self._denied(self._roles.get(zid, f"zid {zid}"), what, key)

    def _denied(self, role: str, what: str, key: str) -> None:
        k = (role, what, key)
        n = self.denials[k] = self.denials.get(k, 0) + 1
        now = time.monotonic()
        if n == 1 or now - self._last.get(k, 0.0) >= REPEAT_S:
            self._last[k] = now
            stamp = time.strftime("%H:%M:%S") + f".{int(time.time() * 1000) % 1000:03d}"
            self._write(
                f"{stamp} WARNING {self.name}: access denied: role {role!r} may not "
                f"{what.lower()} on {key} ({n} so far)"
            )

    def _write(self, text: str) -> None:
        if self._out >= 0:
            os.write(self._out, (text + "\n").encode())
