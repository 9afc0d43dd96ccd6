"""Compile the model with numba where it is installed; plain Python otherwise.

The model is written once, as plain Python on floats and small numpy arrays. numba compiles it
(cached on disk) and makes one control tick about two orders of magnitude cheaper; without
numba, or with NUMBA_DISABLE_JIT=1, the same code runs as it is (see the benchmark).

numba checks a cached function against its own source file only, but the integrator inlines
the whole model: a change to a sub-model would leave a stale integrator in the cache. So the
cache lives in a folder named after a hash of all the model's sources.
"""

import hashlib
import os
from pathlib import Path

# the files the compiled integrator inlines (by path: a hash, not an import)
_ROOT = Path(__file__).resolve().parents[1]  # eha_sim/
_SOURCES = tuple(f"model/{name}.py" for name in (
    "_jit", "params", "motor", "pump", "refeeding", "jack", "friction", "assembled",
    "jacobian")) + (
    "solvers/rosenbrock.py",)


def _cache_dir() -> Path:
    digest = hashlib.sha256()
    for name in _SOURCES:
        digest.update((_ROOT / name).read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "eha" / "numba" / digest.hexdigest()[:16]


try:
    import numba
    from numba import njit as _njit

    numba.config.CACHE_DIR = str(_cache_dir())
    COMPILED = not numba.config.DISABLE_JIT  # whether the model runs compiled

    def jit(fn):
        return _njit(cache=True, fastmath=False)(fn)

except ImportError:  # pragma: no cover - numba is an install requirement
    COMPILED = False

    def jit(fn):
        return fn
