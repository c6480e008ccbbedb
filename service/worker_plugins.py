"""The service's dask worker plugins: every worker at a lower CPU priority, and its kernels loaded at start.

Plugins (not LocalCluster options), so they reach the workers of an external scheduler too (the
compose topology), and workers that join or restart later.
"""

from __future__ import annotations

import os

from distributed.diagnostics.plugin import WorkerPlugin

from worker.tasks import warm_kernels

__all__ = ["lower_priority", "LowerPriority", "KernelWarmup"]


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
    """Imports and warms the kernels once, when each worker starts."""

    name = "rayduff-kernel-warmup"

    def setup(self, worker):  # noqa: D401
        try:
            warm_kernels()
        except Exception:  # noqa: BLE001  (never keep a worker from starting; the first task will tell)
            pass
