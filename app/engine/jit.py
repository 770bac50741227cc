"""numba compilation for the engine, with a cache that cannot go stale.

numba's on-disk cache checks only the source file of the function it compiled: `integrate_one`
inlines `dynamics.rhs`, and after an edit to dynamics.py alone its cached code would still run the
old right-hand side, silently. So the engine's cache lives in a directory named after a hash of
every module with compiled code (`JIT_MODULES`, checked by tests/engine/test_integrator.py): any
edit to one of them starts a fresh cache. The directory is under `NUMBA_CACHE_DIR` when that is set
(the Docker image sets it), else under app/engine/__pycache__/numba.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numba.core.config

JIT_MODULES = ("atmosphere.py", "wind.py", "dynamics.py", "rosenbrock.py", "integrate.py", "uncertainty.py")
"""The engine modules that compile with `njit`: the cache key covers all of them."""

_HERE = Path(__file__).resolve().parent


def _source_key() -> str:
    digest = hashlib.sha256()
    for name in JIT_MODULES:
        digest.update((_HERE / name).read_bytes())
    return digest.hexdigest()[:16]


def _cache_dir() -> str:
    base = os.environ.get("NUMBA_CACHE_DIR") or str(_HERE / "__pycache__" / "numba")
    return os.path.join(base, f"engine-{_source_key()}")


# Read by numba when each function is decorated, so set before any engine module decorates one.
numba.core.config.CACHE_DIR = _cache_dir()  # type: ignore[attr-defined]


def njit(fn: Callable[..., Any] | None = None, **options: Any) -> Any:
    """`numba.njit` with the engine's cache (options as numba's, cache on by default)."""
    options.setdefault("cache", True)
    if fn is None:
        return numba.njit(**options)
    return numba.njit(fn, **options)
