"""The tripod walk the hil tests compare against, run once a session for all of them."""

from __future__ import annotations

from pathlib import Path

WALK = """\
name: hil-walk
description: a few seconds of tripod walking straight ahead
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.3, velocity: {vx: 0.16}}
duration: 3.5
"""


def run_walk(log_dir: Path, profile: str, name: str | None = None, timeout: float = 200) -> dict:
    """WALK in lockstep on `profile`; its figures. A failed run raises with its log's tail."""
    from ragno.experiment.runner import run_scenario
    from ragno.scenario import load_scenario

    name = name or profile
    path = log_dir / "walk.yaml"
    path.write_text(WALK)
    sc = load_scenario(path)
    log_path = log_dir / f"{name}.log"
    with open(log_path, "w") as log:
        try:
            return run_scenario(sc, lockstep=True, profiles=[profile], log=log, timeout=timeout)
        except RuntimeError:
            log.flush()
            raise AssertionError(log_path.read_text()[-4000:]) from None
