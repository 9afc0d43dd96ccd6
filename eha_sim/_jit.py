"""Compile the model with numba where it is installed; plain Python otherwise.

The model is written once, as plain Python on floats and small numpy arrays. numba compiles it
(cached on disk) and makes one control tick about two orders of magnitude cheaper; without
numba, or with NUMBA_DISABLE_JIT=1, the same code runs as it is (see the benchmark).
"""

try:
    from numba import njit as _njit

    def jit(fn):
        return _njit(cache=True, fastmath=False)(fn)

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is an install requirement

    def jit(fn):
        return fn

    HAVE_NUMBA = False
