"""dask settings of the embedded cluster (``rayduff serve`` without ``--scheduler``).

DESIGN CHOICE: the embedded cluster has no dashboard (``dashboard_address=None``), so the
diagnostics that only feed one are turned down: the workers' statistical profiler (it walks
the compute thread's stack every 10 ms), the event-loop tick probe of every server (every
20 ms), and the system monitor (every 0.5 s). The nanny's memory check runs every second
instead of every 0.1 s; a worker is still stopped near its memory limit, one second later at
most. Measured on 2 cores (an idle 2-worker cluster, CPU over 10 s): API process 0.071 ->
0.015 cores, each worker 0.046 -> 0.006 cores; with two workers computing, that CPU was taken
from them (benchmarks/scaling.py). A cluster behind ``--scheduler`` is configured by whoever
runs it (the compose file keeps the dashboards and their diagnostics).

DESIGN CHOICE: the scheduler hands a worker its next task only when it has a free thread
(``worker-saturation`` 1.0; distributed's default 1.1 rounds up to two tasks per one-thread
worker). With a second task already queued on each worker, the order chosen by the service
(longest first, :attr:`worker.planning.Plan.order`) no longer decided what ran last: a
short chunk queued early ran before the long ones submitted after it, and at the end of
benchmarks/scaling.py's map (2 workers) one worker finished 0.2-0.45 s before the other in
four timelines against 0.1-0.15 s at 1.0. The price is one scheduler round trip (a few ms
on loopback) between a worker's tasks. See
https://distributed.dask.org/en/stable/scheduling-policies.html#queuing

These are defaults: a value the user set (``DASK_…`` environment variables, dask's YAML
files) wins, even where it equals distributed's own default. The nanny hands its configuration to the worker processes it starts, so setting
it in the API process before the cluster starts reaches them. See
https://docs.dask.org/en/stable/configuration.html and distributed's ``distributed.yaml``.
"""

from __future__ import annotations

__all__ = ["EMBEDDED_DEFAULTS", "apply_embedded_defaults"]

#: dask configuration key → the embedded cluster's value.
EMBEDDED_DEFAULTS = {
    "distributed.worker.profile.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.scheduler.worker-saturation": 1.0,
}


def _user_set(user: dict, key: str) -> bool:
    """Whether dask's user sources (``user``: YAML files, ``DASK_*`` variables) set ``key``
    (dask treats ``-`` and ``_`` in names alike)."""
    node = user
    for part in key.split("."):
        if not isinstance(node, dict):
            return False
        match = [k for k in node if str(k).replace("_", "-") == part.replace("_", "-")]
        if not match:
            return False
        node = node[match[0]]
    return True


def apply_embedded_defaults() -> None:
    """Set :data:`EMBEDDED_DEFAULTS` in this process's dask configuration, each unless the
    user set that key (even to distributed's own default)."""
    import dask.config

    user = dask.config.collect()  # the YAML files and environment, without packages' defaults
    dask.config.set({k: v for k, v in EMBEDDED_DEFAULTS.items() if not _user_set(user, k)})
