"""The recorder service: `ragno record` writes everything under ragno/<robot>/** to an MCAP file.

The Zenoh callback only queues the raw bytes; a writer thread (`writer.py`) turns them
into channels and zstd chunks, closing a chunk at least every `flush_s` seconds, so a
killed recorder loses at most that much (`ragno.record.mcap_io.recover` reads or repairs
the file). SIGTERM finishes the file (summary and index). See docs/recording.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ragno.services.recorder import session
from ragno.services.recorder.writer import Recorder

from ragno.config import ConfigError, Settings, param
from ragno.msgs import Health
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions
from ragno.runtime.service import entry


@dataclass
class RecorderSettings(Settings):
    out: str = param("", help="output file (default runs/<timestamp>/session.mcap)")
    keys: str = param(
        "",
        help="key expressions to record, comma separated, absolute "
        "(ragno/...) or relative to ragno/<robot>/ (default: everything, **)",
    )
    flush_s: float = param(
        1.0, min=0.05, max=10.0, help="close a chunk at least this often: the most a crash loses"
    )
    chunk_mb: float = param(4.0, min=0.1, max=256.0, help="close a chunk at this size")
    compression: str = param("zstd", choices=("zstd", "lz4", "none"), help="chunk compression")
    derived: bool = param(True, help="also write /tf, /body_pose, /scene (for Foxglove, rerun)")
    derived_hz: float = param(
        50.0, min=0.0, max=1000.0, help="at most this rate per derived channel (0: every message)"
    )
    raw_unknown: bool = param(
        True,
        help="record keys the registry does not know as raw "
        "bytes on a schema-less channel (else skip them)",
    )
    max_queue: int = param(
        1_000_000,
        min=1000,
        max=100_000_000,
        help="messages waiting for the writer before new ones are dropped",
    )


def main(cfg: RecorderSettings, opts: NodeOptions) -> int:
    out = session.output_path(cfg.out)
    exprs = session.key_exprs(cfg.keys, opts.robot)
    with Node("recorder", opts, params=cfg) as node:

        def on_params(_new: Settings) -> None:
            raise ConfigError("recorder parameters are fixed while recording; restart it")

        def on_error(exc: BaseException) -> None:
            # A recorder that cannot write is of no use: say so and stop (exit 1).
            node.set_health(Health.STATE_ERROR, f"writing {out} failed: {exc}")
            node.stop()

        node.on_params(on_params)
        writer, started = session.open_writer(out, opts.robot, exprs, cfg.chunk_mb, cfg.compression)
        rec = Recorder(
            writer,
            flush_s=cfg.flush_s,
            derived=cfg.derived,
            derived_hz=cfg.derived_hz,
            raw_unknown=cfg.raw_unknown,
            max_queue=cfg.max_queue,
            log=node.log,
            on_error=on_error,
        ).start()
        for name, fn in rec.stats().items():
            node.add_stat(name, fn)
        subs = []
        try:
            subs = [node.raw_subscriber(e, rec.on_sample) for e in session.without_overlaps(exprs)]
            node.log.info("recording %s to %s", ", ".join(exprs), out)
            node.spin()
        finally:
            session.undeclare(subs)
            rec.stop({"stopped_unix": f"{time.time():.3f}"})
        session.log_summary(node.log, rec, time.time() - started, out)
    return 1 if rec.error is not None else 0


register, run = entry("recorder", RecorderSettings, main)
