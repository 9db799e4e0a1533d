"""Write the shared vectors' frames and streams as libFuzzer seed files.

python3 firmware/tools/seeds.py tests/vectors/serial build/fuzz/seeds
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    src, out = Path(argv[1]), Path(argv[2])
    out.mkdir(parents=True, exist_ok=True)
    frames = json.loads((src / "frames.json").read_text())
    streams = json.loads((src / "streams.json").read_text())
    items = [(f["name"], f["hex"]) for f in frames["frames"]]
    items += [(r["name"], r["hex"]) for r in frames["rejected_orders"]]
    items += [(s["name"], s["hex"]) for s in streams["streams"]]
    for name, hexdata in items:
        (out / f"seed-{name}").write_bytes(bytes.fromhex(hexdata))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
