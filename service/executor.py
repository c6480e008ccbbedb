"""The dask side of the service: one task per chunk, completions into the ledger, resume.

:class:`Executor` owns a ``distributed.Client``: to an embedded ``LocalCluster``
(``settings.workers`` processes, loopback only) or to ``settings.scheduler``. One control
thread does everything that changes a job's execution, in order, from a queue of events:

* ``start``: write the job's template (metadata only) unless it is there, reconcile chunk
  records found in the store (chunks that finished while the service was down), and submit
  one task per chunk or check part (:mod:`worker.checks`) not yet recorded done, with key
  ``f"{job_id}-{task}"``; a chunk's task depends on the check tasks of its points;
* ``done``: a task finished; record its chunk in the ledger, fail the job if it raised
  (after ``settings.chunk_retries`` retries), mark it successful when every chunk is done.

At start every job left accepted or running is queued again, so an interrupted job resumes
computing only its missing chunks. Requests never compute: they only queue events.
"""

from __future__ import annotations

import logging
import queue
import threading
import traceback
from typing import Any

from service.config import Settings
from service.ledger import ACTIVE, Ledger
from worker.planning import plan
from worker.spec import ScanSpec
from worker.store import JobStore
from worker.tasks import KernelWarmup, run_chunk
from worker.template import build_template

__all__ = ["Executor", "task_key"]

log = logging.getLogger("rayduff.executor")


def task_key(job_id: str, chunk: int) -> str:
    return f"{job_id}-{chunk}"


class Executor:
    def __init__(self, settings: Settings, ledger: Ledger):
        self.settings = settings
        self.ledger = ledger
        self.client = None
        self.cluster = None
        self._events: queue.Queue = queue.Queue()
        self._futures: dict[str, dict[int, Any]] = {}
        self._keys: dict[str, tuple[str, int]] = {}
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self.ready = threading.Event()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Connect to (or start) the cluster, start the control thread, resume active jobs."""
        from distributed import Client, LocalCluster

        s = self.settings
        if s.scheduler:
            log.info("connecting to dask scheduler %s", s.scheduler)
            self.client = Client(s.scheduler, timeout="60s", set_as_default=False)
        else:
            log.info("starting a LocalCluster of %d worker processes", s.workers)
            self.cluster = LocalCluster(
                n_workers=s.workers, threads_per_worker=s.threads_per_worker, processes=True,
                host="127.0.0.1", dashboard_address=None, silence_logs=logging.WARNING,
            )
            self.client = Client(self.cluster, set_as_default=False)
        try:
            self.client.register_plugin(KernelWarmup())
        except Exception:  # noqa: BLE001  (warm-up is an optimisation only)
            log.warning("kernel warm-up plugin not registered", exc_info=True)
        self._thread = threading.Thread(target=self._loop, name="rayduff-executor", daemon=True)
        self._thread.start()
        for job in self.ledger.active():
            log.info("resuming job %s (%s)", job.id, job.status)
            self.enqueue(job.id)
        self.ready.set()

    def stop(self) -> None:
        self._events.put(("stop", None))
        if self._thread is not None:
            self._thread.join(timeout=10)
        self.ready.clear()
        for what, obj in (("client", self.client), ("cluster", self.cluster)):
            if obj is None:
                continue
            try:
                obj.close(timeout=20)
            except Exception:  # noqa: BLE001  (shutting down: nothing more to do)
                log.warning("closing the dask %s failed", what, exc_info=True)

    # ------------------------------------------------------------------ requests' side
    def enqueue(self, job_id: str) -> None:
        """Ask the control thread to start (or resume) ``job_id``."""
        self._events.put(("start", job_id))

    def cancel(self, job_id: str) -> None:
        """Cancel the pending tasks of ``job_id`` (running ones stop at their next block)."""
        with self._lock:
            futures = list(self._futures.pop(job_id, {}).values())
        if futures and self.client is not None:
            try:
                self.client.cancel(futures)
            except Exception:  # noqa: BLE001
                log.warning("cancelling the tasks of %s failed", job_id, exc_info=True)

    def workers(self) -> dict[str, int]:
        """Worker address → threads, as the scheduler sees them."""
        if self.client is None:
            return {}
        if self.client.status != "running":  # reconnecting to a restarted scheduler: answer now, not then
            raise ConnectionError(f"not connected to the dask scheduler (client {self.client.status})")
        return dict(self.client.nthreads(callback_timeout=5))

    def scheduler_address(self) -> str | None:
        try:
            return self.client.scheduler.address if self.client is not None else None
        except Exception:  # noqa: BLE001
            return None

    def store(self, job_id: str) -> JobStore:
        return JobStore(self.settings.stores, job_id, self.settings.storage_options_dict)

    # ------------------------------------------------------------------ control thread
    def _loop(self) -> None:
        while True:
            event, arg = self._events.get()
            if event == "stop":
                return
            try:
                if event == "start":
                    self._start_job(arg)
                elif event == "done":
                    self._task_done(arg)
            except Exception:  # noqa: BLE001  (one bad event never stops the loop)
                log.exception("executor event %s failed", event)

    def _start_job(self, job_id: str) -> None:
        job = self.ledger.get(job_id)
        if job is None or job.status not in ACTIVE:
            return
        try:
            spec = ScanSpec.from_json(job.spec)
            the_plan = plan(spec)
        except ValueError as exc:  # a spec accepted earlier no longer parses (a newer version)
            self._fail(job_id, f"the job's request is no longer valid: {exc}")
            return
        if the_plan.n_tasks != job.n_chunks:
            self._fail(job_id, f"the job was planned as {job.n_chunks} tasks but now plans as {the_plan.n_tasks}")
            return
        store = self.store(job_id)
        try:
            if not job.planned or not store.has_template():
                self.ledger.forget_chunks(job_id)
                store.write_template(build_template(spec, job_id, created=job.created, the_plan=the_plan))
                self.ledger.set_planned(job_id)
            else:
                for chunk, records in store.chunk_records().items():
                    if self.ledger.record_chunk(job_id, chunk, records[0], computed=False):
                        log.info("job %s: chunk %d finished while the service was down", job_id, chunk)
        except Exception as exc:  # noqa: BLE001  (an unwritable or full data folder)
            log.exception("job %s: the result store could not be written", job_id)
            self._fail(job_id, f"could not write the result store under {self.settings.stores}: "
                               f"{type(exc).__name__}: {exc}")
            return
        if job.status == "accepted":
            self.ledger.transition(job_id, "running")
        done = self.ledger.chunks_done(job_id)
        with self._lock:
            live_futures = dict(self._futures.get(job_id, {}))
        live = set(live_futures)
        # check tasks first: chunk tasks depend on them
        missing = [i for i in range(the_plan.n_chunks, the_plan.n_tasks) if i not in done and i not in live]
        missing += [i for i in range(the_plan.n_chunks) if i not in done and i not in live]
        if not missing and not live:
            self._maybe_finish(job_id)
            return
        base = {"root": self.settings.stores, "storage_options": self.settings.storage_options_dict,
                "job_id": job_id, "spec": spec.dumps()}
        futures = {}
        for i in missing:
            key = task_key(job_id, i)
            after = []
            if not the_plan.is_check(i):
                for k in the_plan.checks_of(i):
                    dep = futures.get(k) or live_futures.get(k)
                    if dep is not None:  # else recorded done: its record is in the store
                        after.append(dep)
            fut = self.client.submit(run_chunk, {**base, "chunk": i}, *after, key=key, pure=False,
                                     retries=self.settings.chunk_retries)
            futures[i] = fut
            with self._lock:
                self._keys[key] = (job_id, i)
        with self._lock:
            self._futures.setdefault(job_id, {}).update(futures)
        for fut in futures.values():
            fut.add_done_callback(self._on_done)
        if self.ledger.get(job_id).status not in ACTIVE:  # dismissed while submitting
            self.cancel(job_id)

    def _on_done(self, fut) -> None:  # runs in a client thread: only queue it
        self._events.put(("done", fut))

    def _task_done(self, fut) -> None:
        with self._lock:
            job_id, chunk = self._keys.pop(fut.key, (None, None))
            if job_id is None:
                return
            self._futures.get(job_id, {}).pop(chunk, None)
        job = self.ledger.get(job_id)
        if job is None or job.status not in ACTIVE:
            return
        status = fut.status
        if status not in ("finished", "error"):
            # cancelled or lost, not by us (the job is still active): the scheduler lost it; submit again
            log.warning("job %s: task of chunk %d ended %s; resubmitting", job_id, chunk, status)
            self.enqueue(job_id)
            return
        if status == "error":
            exc = fut.exception()
            tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)[-3:])
            log.error("job %s: chunk %d failed: %s", job_id, chunk, tb)
            self._fail(job_id, f"chunk {chunk} failed after {self.settings.chunk_retries} retries: "
                               f"{type(exc).__name__}: {exc}")
            return
        try:
            record = fut.result()
        except Exception:  # noqa: BLE001  (finished, but the scheduler went away before we fetched it)
            log.warning("job %s: the record of chunk %d could not be fetched; reconciling from the store", job_id, chunk)
            self.enqueue(job_id)  # the chunk's record is in the store (or the chunk is submitted again)
            return
        fut.release()
        kind = record.get("status")
        if kind == "done":
            self.ledger.record_chunk(job_id, chunk, record, computed=True)
        elif kind == "skipped":
            records = self.store(job_id).chunk_records().get(chunk) or [record]
            self.ledger.record_chunk(job_id, chunk, records[0], computed=False)
        else:  # dismissed under our feet: the ledger already says so
            return
        self._maybe_finish(job_id)

    def _maybe_finish(self, job_id: str) -> None:
        job = self.ledger.get(job_id)
        if job is not None and job.status == "running" and job.chunks_done >= job.n_chunks:
            self.ledger.transition(job_id, "successful", f"done: {job.n_chunks} chunks")
            with self._lock:
                self._futures.pop(job_id, None)

    def _fail(self, job_id: str, message: str) -> None:
        job = self.ledger.get(job_id)
        if job is not None and job.status in ACTIVE:
            self.ledger.transition(job_id, "failed", message)
        self.cancel(job_id)
