"""How scenario files are read: YAML whose values keep their line, sections checked
against field specs (type, range, choices, required); every error names ``file:line``."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import yaml

# A scenario is a page of YAML: these bounds refuse a huge file, or a small one whose
# aliases expand into millions of values (11 lines can take minutes and gigabytes).
MAX_FILE_BYTES = 1 << 20
MAX_VALUES = 100_000  # every mapping, sequence and scalar, aliases counted each time used
# libyaml's parser where it is installed (several times faster), the Python one otherwise
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class ScenarioError(ValueError):
    """A scenario that cannot be used; str() is ``source:line: message``."""

    def __init__(self, source: str, line: int | None, message: str):
        self.source, self.line, self.message = source, line, message
        where = f"{source}:{line}" if line else source
        super().__init__(f"{where}: {message}")


# ----------------------------------------------------------------- located YAML values
class _Map(dict):
    """A YAML mapping that remembers its own line and the line of each key (1-based)."""

    line: int = 0
    lines: dict


class _Seq(list):
    line: int = 0
    lines: list


def read_located(text: str, source: str):
    """YAML text -> plain values (dict/list/scalars) whose containers carry line numbers."""
    if len(text) > MAX_FILE_BYTES:
        raise ScenarioError(
            source, None, f"{len(text)} characters: a scenario is at most {MAX_FILE_BYTES} bytes"
        )
    try:
        root = yaml.compose(text, Loader=_LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(
            source, mark.line + 1 if mark else None, f"not valid YAML: {problem}"
        ) from None
    if root is None:
        raise ScenarioError(source, 1, "the file is empty")
    scalars = yaml.constructor.SafeConstructor()
    count = [0]

    def conv(node):
        count[0] += 1
        if count[0] > MAX_VALUES:
            raise ScenarioError(
                source,
                node.start_mark.line + 1,
                f"more than {MAX_VALUES} values once its aliases are expanded "
                "(aliases nested in aliases?)",
            )
        if isinstance(node, yaml.MappingNode):
            out = _Map()
            out.line, out.lines = node.start_mark.line + 1, {}
            for knode, vnode in node.value:
                line = knode.start_mark.line + 1
                if not isinstance(knode, yaml.ScalarNode):
                    raise ScenarioError(source, line, "keys must be plain names")
                key = scalars.construct_object(knode)
                if not isinstance(key, str):
                    raise ScenarioError(source, line, f"key {key!r} is not a name")
                if key in out:
                    raise ScenarioError(
                        source, line, f"duplicate key {key!r} (first on line {out.lines[key]})"
                    )
                out[key] = conv(vnode)
                out.lines[key] = (
                    vnode.start_mark.line + 1
                    if not isinstance(vnode, yaml.MappingNode | yaml.SequenceNode)
                    else line
                )
            return out
        if isinstance(node, yaml.SequenceNode):
            seq = _Seq(conv(n) for n in node.value)
            seq.line = node.start_mark.line + 1
            seq.lines = [n.start_mark.line + 1 for n in node.value]
            return seq
        try:
            return scalars.construct_object(node)
        except yaml.YAMLError as exc:
            raise ScenarioError(source, node.start_mark.line + 1, f"bad value: {exc}") from None

    try:
        return conv(root)
    except RecursionError:
        raise ScenarioError(source, None, "nested too deeply (or an alias inside itself)") from None


# ------------------------------------------------------------------------ field specs
@dataclass(frozen=True)
class FieldSpec:
    """One key of a section: its type, range and whether it must be present."""

    type: str  # float | int | bool | str | floats (a number or a list)
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    required: bool = False
    help: str = ""


def check_value(spec: FieldSpec, raw: Any, where: Callable[[], tuple[int, str]], key: str):
    line, source = where()

    def bad(msg: str):
        return ScenarioError(source, line, f"{key}: {msg}")

    if spec.type == "floats":
        items = list(raw) if isinstance(raw, list) else [raw]
        if not items:
            raise bad("needs at least one number")
        return tuple(
            check_value(FieldSpec("float", spec.min, spec.max), v, where, key) for v in items
        )
    if spec.type == "bool":
        if not isinstance(raw, bool):
            raise bad(f"{raw!r} is not true or false")
        return raw
    if spec.type in ("float", "int"):
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise bad(f"{raw!r} is not a number")
        if spec.type == "int" and not float(raw).is_integer():
            raise bad(f"{raw!r} is not an integer")
        if not math.isfinite(raw):
            raise bad(f"{raw!r} is not a finite number")
        if spec.min is not None and raw < spec.min:
            raise bad(f"{raw} is below the minimum {spec.min}")
        if spec.max is not None and raw > spec.max:
            raise bad(f"{raw} is above the maximum {spec.max}")
        return int(raw) if spec.type == "int" else float(raw)
    if spec.type == "str":
        if not isinstance(raw, str) or not raw.strip():
            raise bad(f"{raw!r} is not a non-empty string")
        if spec.choices and raw not in spec.choices:
            raise bad(f"{raw!r} is not one of {', '.join(spec.choices)}")
        return raw
    raise TypeError(f"unknown field type {spec.type}")


def check_section(
    doc: Any, specs: dict[str, FieldSpec], what: str, source: str, line: int
) -> dict[str, Any]:
    """Validate one mapping against `specs`: unknown keys, types, ranges, required keys."""
    if not isinstance(doc, dict):
        raise ScenarioError(
            source, line, f"{what} must be a mapping (key: value), not {type(doc).__name__}"
        )
    out = {}
    for key, raw in doc.items():
        kline = doc.lines.get(key, doc.line)
        if key not in specs:
            raise ScenarioError(
                source, kline, f"unknown key {key!r} in {what}; known: {', '.join(specs)}"
            )
        out[key] = check_value(
            specs[key], raw, lambda kline=kline: (kline, source), f"{what}.{key}"
        )
    missing = [k for k, s in specs.items() if s.required and k not in out]
    if missing:
        raise ScenarioError(source, doc.line, f"{what} needs {', '.join(missing)}")
    return out
