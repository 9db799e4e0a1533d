"""Compose's variables: ${VAR}, ${VAR:-default}, ${VAR-default}, ${VAR:?err}, ${VAR:+alt}, $$;
and .env files (KEY=VALUE lines) as Compose reads them."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class ComposeError(ValueError):
    """A compose file that cannot be run; the message names the file and the problem."""


def interpolate(
    text: str, env: Mapping[str, str], where: str = "", unset: set[str] | None = None
) -> str:
    """Expand variables the way Compose does; `unset` collects names used without a value."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if c != "$" or i + 1 == n:
            out.append(c)
            i += 1
        elif text[i + 1] == "$":
            out.append("$")
            i += 2
        elif text[i + 1] == "{":
            end = _closing_brace(text, i + 2)
            if end < 0:
                raise ComposeError(f"{where}: unterminated '${{' in {text!r}")
            out.append(_expand(text[i + 2 : end], env, where, unset))
            i = end + 1
        elif m := _NAME.match(text, i + 1):
            if m.group() not in env and unset is not None:
                unset.add(m.group())
            out.append(env.get(m.group(), ""))
            i = m.end()
        else:
            out.append(c)
            i += 1
    return "".join(out)


def _closing_brace(text: str, j: int) -> int:
    depth = 1
    while j < len(text):
        if text.startswith("${", j):
            depth, j = depth + 1, j + 2
            continue
        if text[j] == "}":
            depth -= 1
            if depth == 0:
                return j
        j += 1
    return -1


def _expand(body: str, env: Mapping[str, str], where: str, unset: set[str] | None) -> str:
    m = _NAME.match(body)
    if not m:
        raise ComposeError(f"{where}: invalid variable '${{{body}}}'")
    name, rest = m.group(), body[m.end() :]
    value = env.get(name)
    if rest == "":
        if value is None and unset is not None:
            unset.add(name)
        return value or ""
    for op in (":-", ":?", ":+", "-", "?", "+"):
        if rest.startswith(op):
            arg = rest[len(op) :]
            present = value is not None and (value != "" or ":" not in op)
            if op.endswith("-"):
                return value if present else interpolate(arg, env, where, unset)
            if op.endswith("+"):
                return interpolate(arg, env, where, unset) if present else ""
            if not present:
                msg = interpolate(arg, env, where, unset) or "it must be set"
                raise ComposeError(f"{where}: required variable {name} is missing a value: {msg}")
            return value
    raise ComposeError(f"{where}: invalid variable '${{{body}}}'")


def interpolate_tree(node: Any, env: Mapping[str, str], where: str, unset: set[str]) -> Any:
    if isinstance(node, str):
        return interpolate(node, env, where, unset)
    if isinstance(node, dict):
        return {k: interpolate_tree(v, env, f"{where}.{k}", unset) for k, v in node.items()}
    if isinstance(node, list):
        return [interpolate_tree(v, env, f"{where}[{i}]", unset) for i, v in enumerate(node)]
    return node


def read_env_file(path: Path, env: Mapping[str, str] | None = None) -> dict[str, str]:
    """KEY=VALUE lines (`export`, comments, quotes); unquoted/double-quoted values interpolate."""
    out: dict[str, str] = {}
    for no, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        line = line.removeprefix("export ").strip()
        key, sep, value = line.partition("=")
        key = key.strip()
        if not sep or not _NAME.fullmatch(key):
            raise ComposeError(f"{path}:{no}: expected KEY=VALUE, got {line!r}")
        value = value.strip()
        if len(value) >= 2 and value[0] == value[-1] == "'":
            out[key] = value[1:-1]
            continue
        if len(value) >= 2 and value[0] == value[-1] == '"':
            value = value[1:-1].replace('\\"', '"').replace("\\n", "\n")
        elif " #" in value:
            value = value.split(" #", 1)[0].rstrip()
        out[key] = interpolate(value, {**(env or {}), **out}, f"{path}:{no}")
    return out
