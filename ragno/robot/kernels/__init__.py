"""Compiled (numba, cached) kernels of the gait's hot float loops: their references' bits.

numba is an optional extra (`pip install 'ragno[fast]'`; `AVAILABLE`: it is installed).
The kernels do the very IEEE operations of the reference in the same order (no fastmath,
so no reassociation or fused multiply-add), so a run gives the same bits with or without
them; tests/test_kernels.py checks that on random inputs. A process uses them once it has
loaded them (`first_call_s`; `warm_up` on a thread). The gait service loads them
(`ENABLED`: numba installed, `RAGNO_KERNELS` not `0`): in lockstep on a thread as it
starts, so the CPU of loading (most of it importing numba) overlaps the rest of the
stack's start, in real time before its first tick (what they save: docs/timing.md). The
first load after a change of a kernel file compiles them all, in a child process
(`warm_up`); the ticks take the numpy paths until then.

By subject, each file's kernels and the wrappers that call them:
- `margins`: `ragno.robot.stability.polygon_margin` of a flat batch of poses whose feet
  and points are finite (`polygon_margins`), and of one pose read in place (`margin_one`);
- `legs`: the six legs' IK (`leg_ik`: `ragno.robot.kinematics._ik` of body-frame feet,
  both hip-yaw branches, the reason codes) and one pose's FK in the leg bases (`leg_fk`,
  kinematics' `_fk`), their clearance and CoM (`leg_figures`:
  `stability.adjacent_leg_clearance` and `center_of_mass` in one pass), one pose's CoM
  (`com_one`);
- `stride`: the stride limiter's candidates' cycle feet (`cycle_feet`) and its whole scan
  (`scan`: `ragno.gait.stride.StrideLimiter.evaluate`, candidate by candidate, with the
  attitude-free figures kept in a memo, `scan_memo`);
- `guard`: the governor's look-ahead (`carry_reach`: the feet carried, their reach).
`jit` marks them; a kernel calls another by its name, compiled, across the files too.
Each batch kernel loops over one of one pose or point (`_margin_pose`, `_ik_foot`,
`_pose_figures`, `_carry_xy`). The products with a rotation that these repeat (a foot
into its leg base, the attitude) are plain sums in the reference too
(`kinematics.to_leg_bases`, `kinematics.rotate`): a BLAS product forms them with fused
multiply-adds, which no kernel here repeats.

numba's cache (`__pycache__` beside each file) is keyed on the kernel's own file only,
while a kernel compiles in the ones it calls from the others: so a stamp of every kernel
file's SHA-256 goes beside it, and a process that finds it stale drops the kernels'
cache before loading anything (`cache_current`, `_first_calls`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from ragno.robot.kernels import guard, legs, margins, stride
from ragno.robot.kernels.guard import carry_reach
from ragno.robot.kernels.jit import _KERNELS, _compile
from ragno.robot.kernels.legs import com_one, leg_figures, leg_fk, leg_ik
from ragno.robot.kernels.margins import margin_one, polygon_margins
from ragno.robot.kernels.stride import cycle_feet, scan, scan_memo

AVAILABLE = importlib.util.find_spec("numba") is not None
ENABLED = AVAILABLE and os.environ.get("RAGNO_KERNELS", "").lower() not in ("0", "false", "no")
# Set once `first_call_s` has compiled or loaded every kernel: callers use them from then
# on. A process that never asks (a planner, a test of something else) never imports numba
# (~0.8 s of CPU); until then, and without numba, callers take their numpy paths, which
# give the same bits, so when the kernels come in changes nothing but the time.
ready = False
_loading = threading.Lock()
_MODULES = (margins, legs, stride, guard)  # the files of the compiled code, in order
__all__ = [
    "AVAILABLE",
    "ENABLED",
    "cache_current",
    "carry_reach",
    "com_one",
    "cycle_feet",
    "first_call_s",
    "leg_figures",
    "leg_fk",
    "leg_ik",
    "margin_one",
    "polygon_margins",
    "scan",
    "scan_memo",
    "warm_up",
]


def first_call_s() -> dict[str, float]:
    """Compile or load every kernel (then `ready`): the seconds each one's first call took
    in this process, for the benchmarks; {} without numba."""
    global ready
    if not AVAILABLE:
        return {}
    with _loading:
        out = _first_calls()
    ready = True
    return out


def warm_up(on_ready=None) -> threading.Thread | None:
    """`first_call_s` on a daemon thread (the gait service at its start: the imports and
    the cache overlap the rest of the stack's start, and no tick waits for them);
    `on_ready(seconds)` is called when done. None without numba. A cache older than the
    kernel files is compiled first by a child process: compiling holds a process's GIL
    for seconds at a time, which would starve the ticks (in lockstep past the sim's wait)."""
    if not AVAILABLE:
        return None

    def load() -> None:
        if not cache_current():
            subprocess.run(
                [sys.executable, "-c", "from ragno.robot import kernels; kernels.first_call_s()"],
                stdout=subprocess.DEVNULL,
                check=False,
            )
        took = first_call_s()
        if on_ready is not None:
            on_ready(took)

    th = threading.Thread(target=load, daemon=True, name="kernels-warm-up")
    th.start()
    return th


_ENTRIES = ("_polygon_margins", "_ik", "_leg_figures", "_cycle_feet", "_scan", "_margin_one")
_ENTRIES += ("_carry_reach", "_com_one", "_fk")  # `_first_calls`'
_STAMP = "ragno-kernels.sha256"  # beside numba's cache: the kernel files it was made from


def _sources_digest() -> bytes:
    """The SHA-256 of every kernel file, in order."""
    digest = hashlib.sha256()
    for module in _MODULES:
        digest.update(Path(module.__file__).read_bytes())
    return digest.digest()


def _cache_dir() -> Path:
    return Path(__file__).parent / "__pycache__"


def cache_current() -> bool:
    """numba's cache holds every kernel `first_call_s` calls, of these very files: the stamp
    of all the kernel files, and each kernel's numba index (named by its file, the
    function and its line) recording its own file's SHA-256 (numba's test of a fresh
    cache): loading them will not compile."""
    try:
        if (_cache_dir() / _STAMP).read_bytes() != _sources_digest():
            return False
    except OSError:
        return False
    tag = "py{}{}".format(*sys.version_info[:2])
    for name in _ENTRIES:
        code = _KERNELS[name].__code__
        src = Path(code.co_filename)
        index = src.parent / "__pycache__" / f"{src.stem}.{name}-{code.co_firstlineno}.{tag}.nbi"
        try:
            if hashlib.sha256(src.read_bytes()).digest() not in index.read_bytes():
                return False
        except OSError:
            return False
    return True


def _drop_cache() -> None:
    """Remove numba's cache of the kernel files (a stale stamp: some may be of others)."""
    stems = tuple(f"{Path(m.__file__).stem}." for m in _MODULES)
    for path in _cache_dir().glob("*.nb[ic]"):
        if path.name.startswith(stems):
            path.unlink(missing_ok=True)


def _write_stamp() -> None:
    tmp = _cache_dir() / f"{_STAMP}.{os.getpid()}"
    tmp.write_bytes(_sources_digest())
    os.replace(tmp, _cache_dir() / _STAMP)


def _first_calls() -> dict[str, float]:
    current = cache_current()
    if not current:
        _drop_cache()  # before numba reads any of it
    t0 = time.perf_counter()
    import numba  # noqa: F401 - timed apart: most of a cached load is this import

    out = {"import_numba": round(time.perf_counter() - t0, 3)}
    _compile()
    t0 = time.perf_counter()
    polygon_margins(np.zeros((1, 2)), np.eye(3, 2)[None], np.ones((1, 3), bool))
    out["polygon_margins"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    from ragno.robot import kinematics  # its constants (it imports this module)

    leg_ik(np.ones((1, 6, 3)), -1.0, True, kinematics.ik_consts())
    leg_fk(np.zeros(18), np.ones(6), np.ones(4))
    out["leg_ik"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    from ragno.robot import stability  # its constants (it imports this module)

    leg_figures(np.zeros((1, 6, 3)), stability.leg_consts())
    com_one(np.zeros(18), stability.leg_consts())
    out["leg_figures"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    z = np.zeros((1, 6))
    cycle_feet(np.zeros((6, 3)), np.zeros((1, 3)), z, z > 0, z, z, 0.0, 0.0, 0.0, 1.0)
    out["cycle_feet"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    cyc = (np.zeros((6, 3)), z, z > 0, z, z, np.zeros(4))
    lims = (0.0, 1.0, 0.0)
    ik, lc = kinematics.ik_consts(), stability.leg_consts()
    memo = scan_memo(1, 1)
    scan(cyc, np.zeros((1, 3)), 0.1, np.eye(3), 0.02, lims, True, True, -1.0, ik, lc, memo)
    out["scan"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    margin_one(np.zeros(3), np.eye(6, 3), np.ones(6, bool))
    carry_reach(np.ones((6, 3)), np.zeros(3), np.zeros(6), 0.1, -1.0, ik)
    out["guard"] = round(time.perf_counter() - t0, 3)
    if not current:
        _cache_dir().mkdir(exist_ok=True)
        _write_stamp()
    return out
