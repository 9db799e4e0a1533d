"""Regenerates ragno/msgs from schemas/ (protobuf code, the key registry); --check finds drift."""

from __future__ import annotations

import argparse
import filecmp
import shutil
import sys
import tempfile
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parent.parent
SCHEMAS = REPO / "schemas"
OUT = REPO / "ragno" / "msgs"
PROTO_DIR = SCHEMAS / "ragno" / "msgs"
QOS_FIELDS = {"reliability", "priority", "express", "congestion"}
KEY_FIELDS = {"key", "type", "qos", "rate", "producer", "consumers", "put", "sub", "max_bytes"}
ROLE_WORDS = ("self", "all")  # the key's own service; every role


def _protoc(out_dir: Path) -> None:
    from grpc_tools import protoc  # dev dependency: only regeneration needs it

    include = Path(protoc.__file__).parent / "_proto"
    protos = sorted(str(p.relative_to(SCHEMAS)) for p in PROTO_DIR.glob("*.proto"))
    args = [
        "protoc",
        f"-I{SCHEMAS}",
        f"-I{include}",
        f"--python_out={out_dir}",
        f"--pyi_out={out_dir}",
        *protos,
    ]
    if protoc.main(args) != 0:
        raise SystemExit("protoc failed (see above)")


def render_keys(path: Path) -> str:
    """keys.yaml -> Python source of ragno/msgs/keys.py, validating every entry."""
    doc = yaml.safe_load(path.read_text())
    qos = doc.get("qos", {})
    for name, prof in qos.items():
        bad = set(prof) - QOS_FIELDS
        if bad:
            raise SystemExit(f"{path}: qos {name}: unknown fields {sorted(bad)}")
    lines = [
        '"""Key registry, generated from schemas/keys.yaml by `make proto`. Do not edit."""',
        "",
        "from ragno.msgs.keyspec import KeySpec, QoS",
        "",
        f"ROBOT_DEFAULT = {doc['robot_default']!r}",
        "",
    ]
    for name, prof in qos.items():
        args = ", ".join(f"{k}={v!r}" for k, v in prof.items())
        lines.append(f"QOS_{name.upper()} = QoS({args})")
    lines.append("")
    names = []
    for name, entry in doc["keys"].items():
        bad = set(entry) - KEY_FIELDS
        if bad:
            raise SystemExit(f"{path}: key {name}: unknown fields {sorted(bad)}")
        if entry["qos"] not in qos:
            raise SystemExit(f"{path}: key {name}: unknown qos {entry['qos']!r}")
        names.append(name)
        lines.append(
            f"{name} = KeySpec({name!r}, {entry['key']!r}, {entry['type']!r}, "
            f"QOS_{entry['qos'].upper()}, {float(entry.get('rate', 0))!r}, "
            f"{entry.get('producer', '')!r}, {tuple(entry.get('consumers', []))!r}, "
            f"{_max_bytes(doc, entry, name, path)!r})"
        )
    lines += ["", f"ALL = ({', '.join(names)},)", "BY_NAME = {k.name: k for k in ALL}", ""]
    return "\n".join(lines)


def _max_bytes(doc: dict, entry: dict, name: str, path: Path) -> int:
    """A key's payload bound: its max_bytes, else the registry's max_bytes_default."""
    n = entry.get("max_bytes", doc.get("max_bytes_default", 0))
    if not isinstance(n, int) or isinstance(n, bool) or n < 0:
        raise SystemExit(f"{path}: key {name}: max_bytes must be a whole number >= 0")
    return n


def render_keys_doc(path: Path) -> str:
    """keys.yaml -> docs/keys.md, the registry as a table (checked like the code)."""
    doc = yaml.safe_load(path.read_text())
    lines = [
        "# Key registry",
        "",
        "Generated from `schemas/keys.yaml` by `make proto`; a test fails when it drifts.",
        f"Every key is `ragno/<robot>/<key>` (`<robot>` defaults to `{doc['robot_default']}`).",
        "",
        "| constant | key | type | QoS | rate (Hz) | max bytes | producer | consumers |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, e in doc["keys"].items():
        rate = e.get("rate", 0)
        lines.append(
            f"| `{name}` | `{e['key']}` | `{e['type']}` | {e['qos']} | "
            f"{rate if rate else 'event'} | {_max_bytes(doc, e, name, path) or '-'} | "
            f"{e.get('producer', '')} | {', '.join(e.get('consumers', []))} |"
        )
    lines += [
        "",
        "QoS profiles:",
        "",
        "| profile | reliability | priority | express | congestion |",
        "|---|---|---|---|---|",
    ]
    for name, q in doc.get("qos", {}).items():
        lines.append(
            f"| {name} | {q.get('reliability', '')} | {q.get('priority', '')} | "
            f"{q.get('express', '')} | {q.get('congestion', '')} |"
        )
    return "\n".join(lines) + "\n"


def _roles(doc: dict, path: Path) -> tuple[list[str], dict[str, list[str]]]:
    """The registry's roles (services, then the others) and its groups, checked."""
    raw = doc.get("roles") or {}
    roles = [*raw.get("services", []), *raw.get("others", [])]
    groups = raw.get("groups", {}) or {}
    for name, members in groups.items():
        unknown = sorted(set(members) - set(roles))
        if name in roles or unknown:
            raise SystemExit(f"{path}: role group {name}: a role's name or unknown roles {unknown}")
    return roles, groups


def _who(value, roles: list[str], groups: dict, where: str) -> tuple[str, ...]:
    """A key's `put`/`sub` as role names (`self` kept, `all` and groups expanded)."""
    names = [value] if isinstance(value, str) else list(value or [])
    out: list[str] = []
    for n in names:
        if n == "all":
            out += roles
        elif n in groups:
            out += groups[n]
        elif n in roles or n == "self":
            out.append(n)
        else:
            raise SystemExit(f"{where}: unknown role {n!r} (roles, groups, self, all)")
    return tuple(dict.fromkeys(out))


def access_table(path: Path) -> tuple[list[str], list[tuple[str, str, str, tuple, tuple]]]:
    """keys.yaml -> (roles, [(constant, key, kind, may put, may subscribe)]), every key
    with its `put` and `sub` (the secure mode's policy, docs/security.md)."""
    doc = yaml.safe_load(path.read_text())
    roles, groups = _roles(doc, path)
    rows = []
    for name, e in doc["keys"].items():
        if "put" not in e or "sub" not in e:
            raise SystemExit(f"{path}: key {name}: needs `put` and `sub` (who may publish, read)")
        kind = e["type"] if e["type"] in ("liveliness", "queryable") else "data"
        where = f"{path}: key {name}"
        put, sub = _who(e["put"], roles, groups, where), _who(e["sub"], roles, groups, where)
        rows.append((name, e["key"], kind, put, sub))
    return roles, rows


def render_access(path: Path) -> str:
    """keys.yaml -> Python source of ragno/msgs/access.py (the access-control policy)."""
    roles, rows = access_table(path)
    lines = [
        '"""Access policy, generated from schemas/keys.yaml by `make proto`. Do not edit.',
        "",
        "POLICY: constant -> (key template, kind: data | liveliness | queryable, the roles",
        "that may put (declare the token, serve the queryable), the roles that may subscribe",
        '(watch the tokens, query)); "self" is the service named in the key."""',
        "",
        f"ROLES = {tuple(roles)!r}",
        "",
        "POLICY = {",
    ]
    for name, key, kind, put, sub in rows:
        lines.append(f"    {name!r}: ({key!r}, {kind!r}, {put!r}, {sub!r}),")
    lines += ["}", ""]
    return "\n".join(lines)


POLICY_BEGIN = "<!-- policy table: generated from schemas/keys.yaml by `make proto` -->"
POLICY_END = "<!-- end of the policy table -->"


def render_policy_doc(path: Path) -> str:
    """The policy as a Markdown table, for docs/security.md between the markers."""
    roles, rows = access_table(path)

    def names(who: tuple) -> str:
        return "every role" if set(roles) <= set(who) else ", ".join(who).replace("self", "itself")

    lines = [
        POLICY_BEGIN,
        "",
        "| key | kind | who may put (serve, declare) | who may subscribe (query, watch) |",
        "|---|---|---|---|",
    ]
    for _, key, kind, put, sub in rows:
        lines.append(f"| `{key}` | {kind} | {names(put)} | {names(sub)} |")
    lines += ["", f"Roles: {', '.join(f'`{r}`' for r in roles)}.", "", POLICY_END]
    return "\n".join(lines)


def security_doc_text(path: Path) -> str | None:
    """docs/security.md with its policy table as the registry says now (None: no doc)."""
    if not SECURITY_DOC.exists():
        return None
    text = SECURITY_DOC.read_text()
    head, sep, rest = text.partition(POLICY_BEGIN)
    _, sep2, tail = rest.partition(POLICY_END)
    if not sep or not sep2:
        raise SystemExit(f"{SECURITY_DOC}: the policy table's markers are missing")
    return head + render_policy_doc(path) + tail


KEYS_DOC = REPO / "docs" / "keys.md"
SECURITY_DOC = REPO / "docs" / "security.md"


def generate(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    _protoc(out_dir)
    # protoc writes ragno/msgs/*_pb2.py under out_dir; flatten to out_dir.
    gen = out_dir / "ragno" / "msgs"
    for f in gen.iterdir():
        shutil.move(str(f), out_dir / f.name)
    shutil.rmtree(out_dir / "ragno")
    (out_dir / "keys.py").write_text(render_keys(SCHEMAS / "keys.yaml"))
    (out_dir / "access.py").write_text(render_access(SCHEMAS / "keys.yaml"))


def generated_names(directory: Path) -> set[str]:
    return {
        p.name
        for p in directory.iterdir()
        if p.name.endswith(("_pb2.py", "_pb2.pyi")) or p.name in ("keys.py", "access.py")
    }


def check() -> list[str]:
    """Names of generated files that differ from what schemas/ produces now."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp_dir = Path(tmp)
        generate(tmp_dir)
        fresh, present = generated_names(tmp_dir), generated_names(OUT)
        drift = sorted(fresh ^ present)
        drift += [
            n
            for n in sorted(fresh & present)
            if not filecmp.cmp(tmp_dir / n, OUT / n, shallow=False)
        ]
    if not KEYS_DOC.exists() or KEYS_DOC.read_text() != render_keys_doc(SCHEMAS / "keys.yaml"):
        drift.append("docs/keys.md")
    security = security_doc_text(SCHEMAS / "keys.yaml")
    if security is not None and security != SECURITY_DOC.read_text():
        drift.append("docs/security.md")
    return drift


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--check", action="store_true", help="exit 1 if ragno/msgs is out of date")
    args = p.parse_args(argv)
    if args.check:
        drift = check()
        if drift:
            print("generated code out of date (run `make proto`): " + ", ".join(drift))
            return 1
        print("ragno/msgs matches schemas/")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        generate(Path(tmp))
        for n in generated_names(OUT):
            (OUT / n).unlink()
        for n in generated_names(Path(tmp)):
            shutil.copy(Path(tmp) / n, OUT / n)
    KEYS_DOC.write_text(render_keys_doc(SCHEMAS / "keys.yaml"))
    security = security_doc_text(SCHEMAS / "keys.yaml")
    if security is not None:
        SECURITY_DOC.write_text(security)
    print(f"wrote {len(generated_names(OUT))} files to {OUT.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
