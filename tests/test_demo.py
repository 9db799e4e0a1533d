"""`make demo`'s command end to end: the stack walks the demo, records MCAP and .rrd, summarises."""

from __future__ import annotations

import re
import subprocess

import pytest
from conftest import RAGNO, REPO

from ragno.record import mcap_io


@pytest.mark.slow
def test_demo_walks_records_and_summarises(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [RAGNO, "demo", "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "== summary" in r.stdout and "gait switches" in r.stdout
    summary = mcap_io.summary(out / "session.mcap")
    assert summary is not None and summary.messages > 1000
    topics = set(summary.per_topic)
    for key in ("state/joints", "truth/pose", "cmd/joints", "gait/phase"):
        assert any(t.endswith(key) for t in topics), (key, sorted(topics))
    assert (out / "session.rrd").stat().st_size > 10_000
    assert re.search(r"fell\s+False", r.stdout), r.stdout
