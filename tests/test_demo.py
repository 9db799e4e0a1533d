"""`make demo` end to end: the stack walks and climbs, records MCAP and .rrd, summarises."""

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
    # The second part climbs onto the step: the body ends with its rear feet past the edge
    # (0.25 m; the rear feet stand ~0.16 m behind the body's centre), never touching it.
    step = r.stdout[r.stdout.index("== summary of demo-step-up") :]
    assert re.search(r"fell\s+False", step), step
    x = float(re.search(r"final pose\s+x ([-+.\d]+) m", step).group(1))
    assert x > 0.25 + 0.16, step
    clearance = float(re.search(r"body's least clearance\s+([-.\d]+) mm", step).group(1))
    assert clearance > 0.0, step
    assert mcap_io.summary(out / "step-up.mcap").messages > 1000
