"""The physics tick's substep loop compiled (numba, MuJoCo's C mj_step): the Python loop's bits.

A control tick is 10 physics steps, each with the servos' drive law, the sums for the
tick's means and the foot-switch watch around `mj_step`; in Python that is ~20 numpy
calls a step, and Python right after `mj_step` runs several times slower than in a hot
loop (MuJoCo has taken the caches): more than the physics itself on this machine. The
kernel `run` does the same IEEE operations in the same order (np.interp's arithmetic,
no fastmath), calling libmujoco's `mj_step` on the MjModel/MjData pointers the Python
binding owns, without the GIL; tests/test_substeps.py checks the bits against the Python
loop. It stops after a step in which a watched switch closed: the engine blocks that leg
in Python and calls it again for the rest of the tick.

Optional as the gait's kernels are (`ragno.robot.kernels.ENABLED`: numba installed,
`RAGNO_KERNELS` not 0); `load()` compiles or loads it (its cache beside this file), after
which `ready` is set and SimEngine steps with it. The sim loads it before its first tick.
"""

from __future__ import annotations

import glob
import math
import os
import time

import numpy as np

from ragno.robot import kernels

ready = False
_run = None  # the compiled loop, once loaded


def _libmujoco() -> str | None:
    """The shared library the mujoco binding links (its C mj_step), or None."""
    import mujoco

    found = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    return found[0] if found else None


def _build():
    """The compiled loop (numba imported, libmujoco's symbols made visible to it)."""
    import llvmlite.binding as llb
    import numba
    from numba.core import cgutils
    from numba.extending import intrinsic

    lib = _libmujoco()
    if lib is None:
        return None
    # mj_step is called by name: the cached machine code links it in each process
    llb.load_library_permanently(lib)

    @intrinsic
    def mj_step(typingctx, m, d):
        sig = numba.types.void(numba.types.uintp, numba.types.uintp)

        def codegen(context, builder, signature, args):
            ptr = cgutils.voidptr_t
            fnty = cgutils.ir.FunctionType(cgutils.ir.VoidType(), [ptr, ptr])
            fn = cgutils.get_or_insert_function(builder.module, fnty, "mj_step")
            builder.call(fn, [builder.inttoptr(a, ptr) for a in args])
            return context.get_dummy_value()

        return sig, codegen

    globals()["_mj_step"] = mj_step
    return numba.njit(cache=True, nogil=True, error_model="numpy")(_loop)


def _mj_step(m, d):  # pragma: no cover - replaced by the intrinsic in `_build`
    raise RuntimeError("substeps: not built")


def _loop(  # pragma: no cover - compiled (tests/test_substeps.py runs it against Python)
    m,
    d,
    n,
    refresh,
    since,
    commanded,
    latched,
    enabled,
    limp,
    some_limp,
    q,
    ctrl,
    xp,
    fp,
    slopes,
    drive_sum,
    imu_sum,
    imu,
    touch,
    thr,
    watch,
):
    """Up to n physics steps as SimEngine.step's loop does them (the servo latch at the
    refresh, drive, limp joints, sums, mj_step, the switch watch); (steps done, since,
    a watched switch closed in the last one)."""
    nj = q.shape[0]
    last = xp.shape[0] - 1
    for s in range(n):
        if since >= refresh:
            for j in range(nj):
                latched[j] = commanded[j]
            since = 0
        since += 1
        for j in range(nj):
            if not enabled:
                ctrl[j] = 0.0
                continue
            # np.interp of e = latched - q on (xp, fp): numpy's arithmetic, case by case
            e = latched[j] - q[j]
            if math.isnan(e):
                ctrl[j] = e
            elif e > xp[last]:
                ctrl[j] = fp[last]
            elif e < xp[0]:
                ctrl[j] = fp[0]
            else:
                k = 0
                while k < last and xp[k + 1] <= e:
                    k += 1
                if k == last or xp[k] == e:
                    ctrl[j] = fp[k]
                else:
                    v = slopes[k] * (e - xp[k]) + fp[k]
                    if math.isnan(v):
                        v = slopes[k] * (e - xp[k + 1]) + fp[k + 1]
                        if math.isnan(v) and fp[k] == fp[k + 1]:
                            v = fp[k]
                    ctrl[j] = v
        if some_limp:
            for j in range(nj):
                if limp[j]:
                    ctrl[j] = 0.0
        for j in range(nj):
            drive_sum[j] += ctrl[j]
        _mj_step(m, d)
        for j in range(imu.shape[0]):
            imu_sum[j] += imu[j]
        if watch:
            for j in range(touch.shape[0]):
                if touch[j] > thr[j]:
                    return s + 1, since, True
    return n, since, False


def interp_slopes(xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """np.interp's slopes of (xp, fp), as it forms them: (fp[i+1] - fp[i]) / (xp[i+1] - xp[i])."""
    return (fp[1:] - fp[:-1]) / (xp[1:] - xp[:-1])


def run(*args):
    """The compiled loop (`ready` must be set); arguments as `_loop` takes them."""
    return _run(*args)


def load() -> float | None:
    """Compile or load the loop (then `ready`); the seconds it took, None if it cannot be
    used here (numba not installed, RAGNO_KERNELS=0, no libmujoco beside the binding)."""
    global ready, _run
    if ready:
        return 0.0
    if not kernels.ENABLED:
        return None
    t0 = time.perf_counter()
    fn = _build()
    if fn is None:
        return None
    _first_call(fn)
    _run, ready = fn, True
    return round(time.perf_counter() - t0, 3)


def _first_call(fn) -> None:
    """One call on a throw-away model: the compiled signature SimEngine uses, loaded."""
    import mujoco

    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint name='j' type='hinge'/><geom size='.1'/></body>"
        "</worldbody><actuator><motor joint='j'/></actuator>"
        "<sensor><jointpos joint='j'/></sensor></mujoco>"
    )
    d = mujoco.MjData(m)
    one, off = np.zeros(1), np.zeros(1, dtype=bool)
    xp, fp = np.array([-1.0, 0.0, 1.0]), np.array([-1.0, 0.0, 1.0])
    s = d.sensordata[0:1]
    args = (one, one.copy(), True, off, False, d.qpos[0:1], d.ctrl, xp, fp)
    fn(
        m._address,
        d._address,
        1,
        1,
        1,
        *args,
        interp_slopes(xp, fp),
        one.copy(),
        one.copy(),
        s,
        s,
        np.full(1, math.inf),
        False,
    )
