"""Warm a worker before its first job: the modules a job imports, then the engine's compiled kernels.

A pool process that has never run a job pays, on its first one, for imports the job makes lazily
(the faces method's geometry, scipy's signal and stats for the probability regions, contourpy) and
for loading each numba kernel from the on-disk cache: measured on a 2-core machine, about 0.5 s of
imports and 0.8 s per kernel. The serial kernel and the parallel one are distinct compiled
functions, and a tube job on every core (``worker.context.all_cores``) runs the parallel one even
in a process whose other jobs ran serially. Left to the first job, that is a second or more on the
wall time a user waits for, and on the one-to-two-processes scaling of a tube job.

The two halves run where they are cheapest and safe:

* :func:`import_job_modules` in the worker's main process before the pool forks: the imports are
  shared by every pool process (copy-on-write) and paid once. Nothing here starts a thread, so the
  fork stays safe.
* :func:`load_kernels` in each pool process (``worker_process_init``): a compiled kernel lives in
  the process that loaded it, and running one starts numba's thread pool, which must not exist
  before a fork.
"""

from __future__ import annotations

import importlib
import logging
import os
import time

log = logging.getLogger(__name__)

JOB_MODULES = (
    # The job kinds' engine modules, imported by the runners only when a job of that kind runs.
    "app.engine.reach.faces",
    "app.engine.reach.assembly",
    "app.engine.region",
    "app.engine.montecarlo",
    "app.engine.sensitivity",
    "app.engine.live.outputs",
    "app.engine.live.zones",
    # What those import lazily in turn (seen with sys.modules before and after a faces tube).
    "shapely",
    "contourpy",
    "scipy.signal",
    "scipy.stats",
    "scipy.ndimage",
    "scipy.optimize",
    "scipy.interpolate",
)
"""Imported in the worker's main process before the fork (:func:`import_job_modules`)."""

WARM_UP_CASE = "ce5"
"""The built-in case whose nominal descent loads the kernels (any case compiles the same code)."""


def import_job_modules() -> float:
    """Import :data:`JOB_MODULES`; returns the seconds it took. A module that fails is logged, not fatal."""
    t0 = time.perf_counter()
    for name in JOB_MODULES:
        try:
            importlib.import_module(name)
        except Exception:  # a missing optional module must not stop the worker: its job imports it again
            log.warning("warm-up: could not import %s", name, exc_info=True)
    return time.perf_counter() - t0


def load_kernels(cores: int | None = None) -> float:
    """Run the nominal descent once serially and, on a machine of several cores, on every core.

    Loads the serial and the parallel integration kernels into this process (compiling them if the
    cache is cold). Returns the seconds it took; a failure is logged, not fatal (the first job then
    loads the kernels itself, as it would have without the warm-up).
    """
    t0 = time.perf_counter()
    try:
        import numpy as np

        from app.engine.case import load_case
        from worker.context import all_cores

        case = load_case(WARM_UP_CASE)
        nominal = np.zeros((1, len(case.uncertainty)))
        ground = [float(case.ground_altitude_m)]
        case.simulate_batch(nominal, ground)  # one row: the serial kernel
        if (cores or os.cpu_count() or 1) > 1:
            with all_cores():  # two rows on every core: the parallel kernel
                case.simulate_batch(np.zeros((2, len(case.uncertainty))), ground)
    except Exception:
        log.warning("warm-up: the engine's kernels were not loaded", exc_info=True)
    return time.perf_counter() - t0
