"""The service's dask worker plugins: every worker at a lower CPU priority, and its kernels warmed at start.

Plugins (not LocalCluster options), so they reach the workers of an external scheduler too (the
compose topology), and workers that join or restart later.
"""

from __future__ import annotations

import os

from distributed.diagnostics.plugin import WorkerPlugin

from worker.warmup import Warmup

__all__ = ["lower_priority", "LowerPriority", "KernelWarmup", "warmup_state"]


def lower_priority(nice: int) -> int:
    """Raise the niceness of every thread of this process to at least ``nice``; return it.

    On Linux a niceness belongs to each thread (new threads inherit their creator's), so all
    threads listed in ``/proc/self/task`` are set, not only the calling one. Niceness is only
    ever raised: an unprivileged process could not lower it back.
    """
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:  # not Linux: the process as a whole
        tids = [0]
    for tid in tids:
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < nice:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError:  # the thread ended meanwhile, or not permitted: the others still count
            pass
    return os.getpriority(os.PRIO_PROCESS, 0)


class LowerPriority(WorkerPlugin):
    """Runs each dask worker process (and the threads it starts) at niceness ``nice``.

    DESIGN CHOICE: the workers are CPU-bound and, on a small machine (2 cores, 2 workers), they
    share the cores with the API process; at equal priority a status request that arrives while
    both workers compute waits for the kernel to hand the API a core, and its latency grows
    with the load. At a higher niceness the workers still get every cycle the API does not use,
    but the API is scheduled first (benchmarks/load.py, 2 cores, two runs each: status p99
    133/104 ms at niceness 0, 96/87 at 10, 90/93 at 19; p50 27/20, 9/12, 9/10 ms). 10, not 19,
    by default: as good here, and it leaves room below for work that matters even less.
    A plugin (not a LocalCluster option) so it reaches the workers of an external scheduler
    too (the compose topology), and workers that join or restart later.
    """

    name = "rayduff-lower-priority"

    def __init__(self, nice: int):
        self.nice = int(nice)

    def setup(self, worker):  # noqa: D401
        lower_priority(self.nice)


class KernelWarmup(WorkerPlugin):
    """Starts the warm-up of each worker's kernels (:mod:`worker.warmup`) when the worker starts,
    in a thread beside it; :func:`warmup_state` reads how far it is.

    DESIGN CHOICE: setup returns at once. Compiling here, as before, held every worker (and so
    ``register_plugin``, the service's start and ``/health``) for the whole compile: 157 s on a
    fresh checkout with 2 cores (issue 20). A task that arrives meanwhile waits only for the
    kernel it needs (numba's compiler lock), and the service says that the kernels are warming."""

    name = "rayduff-kernel-warmup"

    def __init__(self):
        self.warmup: Warmup | None = None

    def setup(self, worker):  # noqa: D401
        self.warmup = Warmup().start()


def warmup_state(dask_worker) -> dict:
    """This worker's warm-up as :meth:`worker.warmup.Warmup.snapshot` (``state`` ``unknown``
    where the plugin is not installed); run on each worker by ``Client.run``."""
    plugin = dask_worker.plugins.get(KernelWarmup.name)
    if plugin is None or plugin.warmup is None:
        return {"state": "unknown", "stage": None, "done": 0, "total": 0, "finished": [], "error": None}
    return plugin.warmup.snapshot()
