"""The kernels' registry: which functions are kernels, and their numba dispatchers.

`_jit` marks a kernel (plain Python until `_compile` binds its numba dispatcher in its
place, in every kernel module that names it, so that a kernel calls another by its name,
compiled), and `_c` makes an array as a kernel takes it."""

from __future__ import annotations

import sys

import numpy as np

_KERNELS: dict[str, object] = {}  # name -> the Python function, in definition order
_DISPATCHERS: dict[int, tuple] = {}  # id of a kernel -> (it, its numba dispatcher)


def _jit(fn):
    """fn, a kernel: plain Python until `_compile` puts its numba dispatcher in its place
    (importing numba only then: it costs a process ~0.5 s that never needs a kernel)."""
    _KERNELS[fn.__name__] = fn
    return fn


def _compile() -> None:
    """Every kernel's name, in every module of the kernels that binds it, bound to its
    numba dispatcher (each compiled on its first call, the machine code cached on disk)."""
    import numba

    for fn in _KERNELS.values():
        if id(fn) not in _DISPATCHERS:
            _DISPATCHERS[id(fn)] = (fn, numba.njit(cache=True, error_model="numpy")(fn))
    for name in list(sys.modules):
        if name.startswith(__package__ + "."):
            space = vars(sys.modules[name])
            for key, value in list(space.items()):
                hit = _DISPATCHERS.get(id(value))
                if hit is not None and hit[0] is value:
                    space[key] = hit[1]


def _c(a, dtype=np.float64) -> np.ndarray:
    """a as a kernel takes it: a C-contiguous, writeable array of dtype (one compiled
    signature: numba types read-only and strided arrays apart), a itself if it is one
    (np.require's checks cost more than most kernels' work here)."""
    if type(a) is np.ndarray and a.dtype == dtype:
        f = a.flags
        if f.c_contiguous and f.writeable:
            return a
    return np.array(a, dtype=dtype, order="C")
