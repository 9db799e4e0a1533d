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
KEY_FIELDS = {"key", "type", "qos", "rate", "producer", "consumers"}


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
            f"{entry.get('producer', '')!r}, {tuple(entry.get('consumers', []))!r})"
        )
    lines += ["", f"ALL = ({', '.join(names)},)", "BY_NAME = {k.name: k for k in ALL}", ""]
    return "\n".join(lines)


def render_keys_doc(path: Path) -> str:
    """keys.yaml -> docs/keys.md, the registry as a table (checked like the code)."""
    doc = yaml.safe_load(path.read_text())
    lines = [
        "# Key registry",
        "",
        "Generated from `schemas/keys.yaml` by `make proto`; a test fails when it drifts.",
        f"Every key is `ragno/<robot>/<key>` (`<robot>` defaults to `{doc['robot_default']}`).",
        "",
        "| constant | key | type | QoS | rate (Hz) | producer | consumers |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, e in doc["keys"].items():
        rate = e.get("rate", 0)
        lines.append(
            f"| `{name}` | `{e['key']}` | `{e['type']}` | {e['qos']} | "
            f"{rate if rate else 'event'} | {e.get('producer', '')} | "
            f"{', '.join(e.get('consumers', []))} |"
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


KEYS_DOC = REPO / "docs" / "keys.md"


def generate(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    _protoc(out_dir)
    # protoc writes ragno/msgs/*_pb2.py under out_dir; flatten to out_dir.
    gen = out_dir / "ragno" / "msgs"
    for f in gen.iterdir():
        shutil.move(str(f), out_dir / f.name)
    shutil.rmtree(out_dir / "ragno")
    (out_dir / "keys.py").write_text(render_keys(SCHEMAS / "keys.yaml"))


def generated_names(directory: Path) -> set[str]:
    return {
        p.name
        for p in directory.iterdir()
        if p.name.endswith(("_pb2.py", "_pb2.pyi")) or p.name == "keys.py"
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
    print(f"wrote {len(generated_names(OUT))} files to {OUT.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
