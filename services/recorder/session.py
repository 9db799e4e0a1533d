"""A recording session: the output file and its metadata, the key expressions, the summary."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

from ragno.services.recorder.writer import Recorder

from ragno.config import ConfigError
from ragno.msgs.keyspec import ROOT, all_keys
from ragno.record import mcap_io

CLOCK_CONVENTION = (
    "log_time = receive time (wall, ns); publish_time = header.stamp "
    "(stack clock: sim time in simulation, wall time on hardware)"
)


def default_out(now: float | None = None) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    return str(Path("runs") / stamp / "session.mcap")


def output_path(out: str) -> str:
    """--out (default runs/<timestamp>/session.mcap), its folder made; never overwritten."""
    out = out or default_out()
    if os.path.exists(out):
        raise ConfigError(f"output file {out} exists; choose another --out")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    return out


def key_exprs(spec: str, robot: str) -> list[str]:
    """The subscriptions for --keys: absolute, or relative to ragno/<robot>/."""
    if not spec.strip():
        return [all_keys(robot)]
    out = []
    for part in (p.strip() for p in spec.split(",")):
        if part:
            out.append(part if part.startswith(f"{ROOT}/") else f"{ROOT}/{robot}/{part}")
    return out


def without_overlaps(exprs: list[str]) -> list[str]:
    """Drop expressions another one includes, so no message is recorded twice."""
    import zenoh

    kes = [zenoh.KeyExpr(e) for e in dict.fromkeys(exprs)]
    return [
        str(k)
        for i, k in enumerate(kes)
        if not any(
            j != i and o.includes(k) and not (k.includes(o) and j > i) for j, o in enumerate(kes)
        )
    ]


def open_writer(
    out: str, robot: str, exprs: list[str], chunk_mb: float, compression: str
) -> tuple[mcap_io.McapWriter, float]:
    """The MCAP writer with the recording's metadata, and the time the recording started."""
    writer = mcap_io.McapWriter(
        out,
        chunk_size=int(chunk_mb * 1024 * 1024),
        compression=compression,
        library=f"{mcap_io.LIBRARY} ragno-recorder",
    )
    started = time.time()
    writer.add_metadata(
        "ragno.recording",
        {
            "robot": robot,
            "keys": ",".join(exprs),
            "started_unix": f"{started:.3f}",
            "host": os.uname().nodename,
            "clock": CLOCK_CONVENTION,
        },
    )
    return writer, started


def undeclare(subs: list) -> None:
    """Stop the subscriptions, so nothing new arrives while the queue drains."""
    for sub in subs:
        try:
            sub.undeclare()
        except Exception:  # noqa: BLE001 - a session already closing may refuse
            pass


def log_summary(log: logging.Logger, rec: Recorder, took: float, out: str) -> None:
    log.info(
        "recorded %d messages (%d derived, %d dropped, %d malformed, %d lost "
        "upstream by seq) in %.1f s, %.1f MB to %s",
        rec.written,
        rec.derived_written,
        rec.dropped,
        rec.malformed,
        rec.gaps,
        took,
        rec.writer.bytes_written / 1e6,
        out,
    )
