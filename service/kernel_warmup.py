"""The service's view of its workers' kernel warm-up (:mod:`worker.warmup`): what ``/health``
says, and the lines ``rayduff serve`` prints while the workers compile.

Each worker warms its kernels in a thread of its own (:class:`service.worker_plugins.KernelWarmup`);
:class:`WarmupWatch` asks every worker how far it is (``Client.run``, answered by the worker's
event loop, not its task thread, so it answers while a kernel compiles) and logs each stage as a
worker starts and ends it, until every worker is ready.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Literal

from service.worker_plugins import warmup_state

__all__ = ["WarmupWatch", "KernelsState", "overall"]

log = logging.getLogger("rayduff.service")

KernelsState = Literal["ready", "warming", "failed", "unknown"]

#: Seconds a snapshot of the workers' warm-up is reused (``/health`` may be polled often).
SNAPSHOT_TTL_S = 1.0
#: Seconds between two looks while following the warm-up.
FOLLOW_EVERY_S = 0.5
#: Seconds a worker's last answer stands while the workers do not answer (:meth:`WarmupWatch.snapshot`).
SILENT_HOLD_S = 60.0


def overall(per_worker: dict[str, dict]) -> KernelsState:
    """One word for the cluster: ``failed`` if a worker's warm-up failed, ``warming`` while one
    is pending or compiling, ``ready`` when every worker is (``unknown``: no worker answered, or
    the warm-up plugin is not on them)."""
    states = {w["state"] for w in per_worker.values()}
    if not states or states == {"unknown"}:
        return "unknown"
    if "failed" in states:
        return "failed"
    if states & {"pending", "compiling"}:
        return "warming"
    return "ready"


class WarmupWatch:
    """The warm-up of the workers of ``client``'s cluster."""

    def __init__(self, client):
        self.client = client
        self._lock = threading.Lock()
        self._cached: tuple[float, dict[str, dict]] = (0.0, {})
        self._answered: tuple[float, dict[str, dict]] = (0.0, {})  # the last answer, and when
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def snapshot(self) -> dict[str, dict]:
        """Worker address → its warm-up (:func:`service.worker_plugins.warmup_state`), at most
        :data:`SNAPSHOT_TTL_S` old. When the workers do not answer within 3 s, their last answer
        stands for :data:`SILENT_HOLD_S` after it came; {} when there is none that recent.

        DESIGN CHOICE: a worker compiling a kernel may not answer within 3 s: numba's compiler
        holds the GIL for seconds at a time, and ``Client.run`` waits for every worker. Without
        the hold, ``/health`` said ``kernels: unknown`` in the middle of a warm-up, and a test
        waiting for ``ready`` took that for the warm-up's end."""
        with self._lock:
            at, cached = self._cached
            now = time.monotonic()
            if now - at < SNAPSHOT_TTL_S:
                return cached
            try:
                fresh = self.client.run(warmup_state, on_error="return", callback_timeout=3)
                fresh = {w: s for w, s in fresh.items() if isinstance(s, dict)}
            except Exception:  # noqa: BLE001  (a cluster that does not answer: /health says so elsewhere)
                fresh = {}
            now = time.monotonic()
            if fresh:
                self._answered = (now, fresh)
            else:
                answered_at, last = self._answered
                fresh = last if now - answered_at < SILENT_HOLD_S else {}
            self._cached = (now, fresh)
            return fresh

    def follow(self) -> None:
        """Log every stage each worker starts and ends, in a daemon thread, until all are ready."""
        self._thread = threading.Thread(target=self._follow, name="rayduff-warmup-watch", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()

    def _follow(self) -> None:
        seen: dict[str, tuple[int, str | None]] = {}
        t0 = time.monotonic()
        while not self._stop.is_set():
            per_worker = self.snapshot()
            for address, s in sorted(per_worker.items()):
                key = (s["done"], s["state"])
                if seen.get(address) == key:
                    continue
                old_done = seen.get(address, (0, None))[0]
                for f in s["finished"][old_done:]:
                    log.info("kernels %s: %s %s in %.1f s", address, f["stage"],
                             "compiled" if f["compiled"] else "loaded from numba's cache", f["seconds"])
                if s["state"] == "compiling":
                    log.info("kernels %s: stage %d of %d: %s", address, s["done"] + 1, s["total"], s["stage"])
                elif s["state"] == "failed":
                    log.error("kernels %s: warm-up failed: %s (the jobs that need it will fail with it)",
                              address, s["error"])
                seen[address] = key
            state = overall(per_worker)
            if state == "ready":
                log.info("kernels ready on %d workers after %.1f s", len(per_worker), time.monotonic() - t0)
                return
            if state == "failed":
                return
            self._stop.wait(FOLLOW_EVERY_S)
