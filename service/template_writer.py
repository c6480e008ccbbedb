"""Job templates written in a helper process: :class:`TemplateWriter` and the function it runs.

A template is the job's dataset metadata and coordinates (:func:`worker.template.build_template`),
written once per job before its chunk tasks run.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from worker.planning import plan
from worker.spec import ScanSpec
from worker.store import JobStore
from worker.template import build_template

from .worker_plugins import lower_priority

__all__ = ["TemplateWriter", "write_template"]

log = logging.getLogger("rayduff.executor")


def write_template(root: str, storage_options: dict[str, Any], job_id: str, spec: dict[str, Any] | str,
                   created: str | None, the_plan=None) -> None:
    """Build and write job ``job_id``'s template (what :class:`TemplateWriter`'s helper runs)."""
    scan = ScanSpec.from_json(spec)
    JobStore(root, job_id, storage_options).write_template(
        build_template(scan, job_id, created=created, the_plan=the_plan or plan(scan)))


def _helper_started(parent: int, nice: int = 0) -> None:
    """In the helper process: run at niceness ``nice``; leave as soon as the service is gone."""
    if nice > 0:
        lower_priority(nice)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, name="rayduff-parent-watch", daemon=True).start()


class TemplateWriter:
    """Writes job templates in one helper process, spawned when the executor starts.

    DESIGN CHOICE: a template is metadata only, but building it (xarray over dask zeros) and
    writing it (zarr, through its own I/O thread) is ~85 ms of pure Python per job. In the API
    process that work holds the GIL in 5 ms slices against the event loop, so every socket read
    or write of every status request waited for it (the convoy effect: p99 grew with the
    submission rate), and the control thread, serialised behind it, started each job seconds
    late (benchmarks/load.py at niceness 19: status p99 165-172 ms in-process, 97-104 ms with
    the helper). In a process of its own it runs on its own interpreter; the control thread only
    waits for the answer (without the GIL). The helper runs at the workers' niceness
    (``worker_nice``): at niceness 0 it took half a core from the API with 200 jobs in 30 s
    (top); niced, status p50 7.8/9.5 -> 5.7/5.2 ms (p99 61/86 -> 74/56 ms, noise) for small
    jobs' turnaround p50 3.0 -> 3.9-4.6 s: a job starts a little later, a status request
    never waits for a template. Errors come back as they were raised (an unwritable
    or full store root fails the job naming the OS error); a helper that died is replaced once
    per write; where no helper process can be started it writes in-process as before.
    """

    def __init__(self, nice: int = 0) -> None:
        self.nice = int(nice)
        self._pool: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()
        self._in_process = False

    def _get(self) -> ProcessPoolExecutor | None:
        with self._lock:
            if self._pool is None and not self._in_process:
                try:
                    self._pool = ProcessPoolExecutor(
                        max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                        initializer=_helper_started, initargs=(os.getpid(), self.nice))
                except (OSError, NotImplementedError, ImportError):  # no process pools here (no semaphores)
                    log.warning("no helper process for templates; writing them in the API process", exc_info=True)
                    self._in_process = True
            return self._pool

    def start(self) -> None:
        """Spawn the helper now (its imports take seconds), not at the first job."""
        pool = self._get()
        if pool is not None:
            pool.submit(int)

    def write(self, *args: Any) -> None:
        """:func:`write_template` ``(*args)`` in the helper; raises what it raised."""
        for attempt in (1, 2):
            pool = self._get()
            if pool is None:
                return write_template(*args)
            try:
                return pool.submit(write_template, *args).result()
            except BrokenProcessPool:  # the helper died (killed, out of memory): a new one, once
                with self._lock:
                    if self._pool is pool:
                        self._pool = None
                    if attempt == 2:  # it cannot live (an import fails there?): write here from now on
                        self._in_process = True
                pool.shutdown(wait=False, cancel_futures=True)
                log.warning("the template helper process died; %s", "starting another" if attempt == 1 else
                            "writing templates in the API process from now on", exc_info=attempt == 2)
        return write_template(*args)

    def stop(self) -> None:
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
