"""`ragno replay` says what it could not read of a damaged recording, and exits 1 when it
could read nothing (issue 16: a half file replayed with exit 0 and no word, 200 flipped
bytes replayed nothing with exit 0)."""

from __future__ import annotations

import json
import os

import pytest
from conftest import wait_until
from test_replay import make_recording

from ragno.record import mcap_io
from ragno.record.replay import losses

FLIPS = 200


def _replay(start_service, path):
    svc = start_service("replay", str(path), "--as-fast-as-possible", "--json", "--quiet")
    assert wait_until(lambda: svc.proc.poll() is not None, 30), svc.output()
    out = svc.output()
    return svc.proc.returncode, json.loads(out[out.index("{") : out.rindex("}") + 1]), out


def _recorded(path) -> int:
    return sum(len(v) for v in make_recording(path, "recorded").values()) + 2  # health, log


@pytest.mark.slow
def test_a_truncated_recording_says_what_was_lost(start_service, tmp_path):
    path = tmp_path / "rec.mcap"
    total = _recorded(path)
    size = os.path.getsize(path)
    os.truncate(path, size // 2)
    rc, result, out = _replay(start_service, path)
    assert rc == 0, out
    assert 0 < result["read"] < total
    assert any("cut short" in what for what in result["lost"]), result
    assert "warning:" in out and "cut short" in out


@pytest.mark.slow
def test_a_recording_of_which_nothing_reads_exits_1(start_service, tmp_path):
    path = tmp_path / "rec.mcap"
    _recorded(path)
    data = bytearray(path.read_bytes())
    # 200 bytes flipped over the file past its magic: every chunk is damaged
    for k in range(FLIPS):
        i = 8 + 1 + k * (len(data) - 16) // FLIPS
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))
    rc, result, out = _replay(start_service, path)
    assert rc == 1, out
    assert result["read"] == 0 and result["lost"], result
    assert "nothing could be read from" in out


def test_losses_in_words():
    scan = mcap_io.ScanResult(messages=10, truncated=True, complete_bytes=600, bad_chunks=2)
    info = mcap_io.FileSummary(40, 0, 1, {}, {})
    words = losses(scan, info, 1000)
    assert words[0].startswith("the file is cut short: 400 of its 1000 bytes")
    assert words[1] == "2 damaged chunk(s) skipped, with their messages"
    assert words[2] == "30 of the 40 recorded messages could not be read"
    assert losses(mcap_io.ScanResult(messages=40), info, 1000) == []
