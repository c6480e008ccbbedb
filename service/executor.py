"""The dask side of the service: one task per chunk, completions into the ledger, resume.

:class:`Executor` owns a ``distributed.Client``: to the cluster ``settings.cluster`` names
(:mod:`service.clusters`: an embedded ``LocalCluster`` of ``settings.workers`` processes on
loopback by default, dask-jobqueue's or dask-kubernetes', adaptive where asked) or to a scheduler
address; it publishes the service's code hash on the scheduler (:mod:`service.code_check`). One control
thread does everything that changes a job's execution, in order, from a queue of events:

* ``start``: write the job's template (metadata only) unless it is there, reconcile chunk
  records found in the store (chunks that finished while the service was down), and submit
  one task per chunk or check part (:mod:`worker.checks`) not yet recorded done, with key
  ``f"{job_id}-{task}"``, longest first; a chunk's task is submitted once the check tasks of
  its points are done; at most
  a window of a job's tasks is submitted at once (:data:`SUBMIT_WINDOW`), and jobs share the
  cluster round-robin, the tasks of users with less compute in flight first (:func:`task_priority`);
* ``done``: a task finished (those waiting in a row are handled together); record its chunk
  in the ledger (and, for a job whose result comes in levels, the levels done:
  :mod:`service.levels`), fail the job if it raised (after ``settings.chunk_retries``
  retries), mark it successful when every chunk is done (its kind's end attributes, such as a
  refined map's computed fraction, written into its store with ``job_status``), submit the
  job's next tasks.

Templates are written by a helper process (:class:`TemplateWriter`), and the workers run at a
lower CPU priority (:class:`LowerPriority`), so the API process stays free to answer.

At start every job left accepted or running is queued again, so an interrupted job resumes
computing only its missing chunks. Requests never compute: they only queue events.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import traceback
from typing import Any

from service.clusters import adapt, start_cluster
from service.code_check import publish as publish_code_hash
from service.config import Settings
from service.kernel_warmup import WarmupWatch
from service.ledger import Ledger
from service.levels import LevelCounter
from service.quotas import tiers
from service.task_queue import TaskQueue
from service.template_writer import TemplateWriter
from service.worker_plugins import KernelWarmup, LowerPriority
from worker.planning import plan
from worker.spec import ScanSpec
from worker.status import ACTIVE
from worker.store import JobStore
from worker.tasks import run_chunk

__all__ = ["Executor", "task_key", "task_priority"]

log = logging.getLogger("rayduff.executor")


#: Longest a dismissal waits for the job's running tasks to end (seconds; :meth:`Executor.dismiss`).
DISMISS_WAIT_S = 30.0

#: Most "done" events handled together (their records fetched in one gather).
DONE_BATCH = 256

#: Fewest tasks of one job with the scheduler at once (4 per worker thread when the cluster is
#: larger); the rest are submitted as those finish.
SUBMIT_WINDOW = 128


def task_key(job_id: str, chunk: int) -> str:
    return f"{job_id}-{chunk}"


#: How far one priority tier (:func:`service.quotas.tiers`) lowers a task: more than any rank.
TIER_STEP = 10**9


def task_priority(rank: int, tier: int = 0) -> int:
    """The dask priority of the ``rank``-th task a job submits at once (higher runs first), of a
    job whose owner is in priority tier ``tier`` (0: the least compute in flight)."""
    # DESIGN CHOICE: fair shares between users: a tier lowers every task of the owner below all
    # tasks of the owners with less in flight (service/quotas.py), so a user's 100-point job is
    # not queued behind a colleague's 10^6-point one; within a tier the round-robin below holds.
    # A tier is fixed when a task is submitted (dask keeps a task's priority), and a large job's
    # tasks go out a window at a time, so its later windows take the tier its owner has then.
    # DESIGN CHOICE: jobs share the cluster round-robin: the k-th task of every job runs before
    # the (k+1)-th of any job, submission order deciding among equals. By default dask runs
    # separate submissions first come, first served, so one large job held every worker until
    # its last chunk and a one-chunk job submitted after it waited all that time
    # (benchmarks/load.py: small jobs' turnaround p99 52 s behind a 72-chunk job). The price: a
    # large job yields one round to every job submitted while it runs, so under a steady stream
    # of new jobs it finishes later than first come, first served would have it.
    return -int(rank) - TIER_STEP * int(tier)


class Executor:
    def __init__(self, settings: Settings, ledger: Ledger):
        self.settings = settings
        self.ledger = ledger
        self.client = None
        self.cluster = None
        self._events: queue.Queue = queue.Queue()
        self._futures: dict[str, dict[int, Any]] = {}
        self._ranks: dict[str, dict[int, int]] = {}  # job → the rank each of its live tasks was submitted with
        self._keys: dict[str, tuple[str, int]] = {}
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._templates = TemplateWriter(settings.worker_nice)
        self._unsubmitted: dict[str, tuple[Any, Any]] = {}  # job → (spec, plan) while tasks wait to be submitted
        self._queues: dict[str, TaskQueue] = {}  # job → its tasks done and submitted, since its last start
        self._threads = (0, 0.0)  # worker threads the scheduler had, and when it was asked
        self._levels = LevelCounter()  # the levels done of jobs whose result comes in levels
        self.ready = threading.Event()
        self.warmup: WarmupWatch | None = None  # the workers' kernel warm-up, once the cluster is there

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Connect to (or start) the cluster, start the control thread, resume active jobs."""
        from distributed import Client

        s = self.settings
        address = s.cluster_address
        if address:
            log.info("connecting to dask scheduler %s", address)
            self.client = Client(address, timeout="60s", set_as_default=False)
        else:
            self.cluster = start_cluster(s)
            self.client = Client(self.cluster, set_as_default=False)
            adapt(self.cluster, s)
        # before any task: a `rayduff worker` joining later compares its code with this one's
        publish_code_hash(self.client)
        if s.worker_nice > 0:  # first, so the warm-up already runs at the lower priority
            try:
                self.client.register_plugin(LowerPriority(s.worker_nice))
            except Exception:  # noqa: BLE001  (priority is an optimisation only)
                log.warning("worker priority plugin not registered", exc_info=True)
        try:
            self.client.register_plugin(KernelWarmup())  # returns at once: each worker warms in a thread
        except Exception:  # noqa: BLE001  (warm-up is an optimisation only)
            log.warning("kernel warm-up plugin not registered", exc_info=True)
        self.warmup = WarmupWatch(self.client)
        self.warmup.follow()
        self._templates.start()
        self._thread = threading.Thread(target=self._loop, name="rayduff-executor", daemon=True)
        self._thread.start()
        for job in self.ledger.active():
            log.info("resuming job %s (%s)", job.id, job.status)
            self.enqueue(job.id)
        self.ready.set()

    def stop(self) -> None:
        if self.warmup is not None:
            self.warmup.stop()
        self._events.put(("stop", None))
        if self._thread is not None:
            self._thread.join(timeout=10)
        self.ready.clear()
        self._templates.stop()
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
        self._cancel(job_id, self._take(job_id))

    def _take(self, job_id: str) -> list:
        """Forget ``job_id``'s futures and its tasks not yet submitted; return the futures."""
        with self._lock:
            self._unsubmitted.pop(job_id, None)
            self._ranks.pop(job_id, None)
            self._queues.pop(job_id, None)
            return list(self._futures.pop(job_id, {}).values())

    def _cancel(self, job_id: str, futures: list) -> None:
        if futures and self.client is not None:
            try:
                self.client.cancel(futures)
            except Exception:  # noqa: BLE001
                log.warning("cancelling the tasks of %s failed", job_id, exc_info=True)

    def dismiss(self, job_id: str, timeout: float = DISMISS_WAIT_S) -> int:
        """Cancel the pending tasks of ``job_id`` and wait, at most ``timeout`` seconds, until
        its running ones have ended; return how many were still running after that.

        Call it once the job's ``dismissed`` marker is in its store. A running task sees the
        marker at its next block and ends without writing; one that had already passed its
        last check writes its region and record, finds the marker, and removes them.

        DESIGN CHOICE: dask cannot stop a task that runs (a cancelled task's thread goes on
        to its end), so cancelling alone left a window: a task that had checked for the
        marker just before it was written still wrote afterwards, after DELETE had answered
        and the store was removed (tests/test_faults_dismiss.py holds a task between its
        region and its record: its ``chunks`` folder reappeared until the task removed it).
        Waiting for the tasks the scheduler reports running (``Client.processing``) closes
        it: the caller removes the store once more after this returns, and then no task of
        the job writes. A task that started after the marker
        was written sees it at its first check, so the pending ones are only cancelled. The
        wait is ~0.5-2 s (one kernel call, worker.kind_support.simulation.SUBBLOCK_POINTS,
        and the tasks' throttled store check); a worker that does not answer within
        ``timeout`` is logged and not waited for.
        """
        futures = self._take(job_id)
        if not futures or self.client is None:
            return 0
        try:
            if self.client.status != "running":
                raise ConnectionError(f"not connected to the dask scheduler (client {self.client.status})")
            processing = {str(k) for keys in self.client.processing().values() for k in keys}
        except Exception:  # noqa: BLE001  (no scheduler to ask: cancel, as before)
            log.warning("job %s: could not ask the scheduler which tasks run; cancelling all", job_id, exc_info=True)
            processing = set()
        running = [f for f in futures if str(f.key) in processing]
        self._cancel(job_id, [f for f in futures if str(f.key) not in processing])
        deadline = time.monotonic() + timeout
        for fut in running:  # (this client is not dask's default, so no distributed.wait)
            try:
                fut.exception(timeout=max(0.01, deadline - time.monotonic()))
            except Exception:  # noqa: BLE001  (still running at the deadline, or the scheduler went away)
                pass
        left = sum(1 for f in running if not f.done())
        if left:
            log.warning("job %s dismissed: %d of its tasks still running after %.0f s", job_id, left, timeout)
        self._cancel(job_id, running)
        return left

    def workers(self) -> dict[str, int]:
        """Worker address → threads, as the scheduler sees them."""
        if self.client is None:
            return {}
        if self.client.status != "running":  # reconnecting to a restarted scheduler: answer now, not then
            raise ConnectionError(f"not connected to the dask scheduler (client {self.client.status})")
        return dict(self.client.nthreads(callback_timeout=5))

    def kernels(self) -> dict[str, dict]:
        """Worker address → its kernel warm-up (:mod:`worker.warmup`; {} before the cluster is up)."""
        return self.warmup.snapshot() if self.warmup is not None else {}

    def scheduler_address(self) -> str | None:
        try:
            return self.client.scheduler.address if self.client is not None else None
        except Exception:  # noqa: BLE001
            return None

    def store(self, job_id: str) -> JobStore:
        return JobStore(self.settings.stores, job_id, self.settings.storage_options_dict)

    # ------------------------------------------------------------------ control thread
    def _loop(self) -> None:
        held = None  # the event that ended a batch of "done" events, handled next
        while True:
            event, arg = held if held is not None else self._events.get()
            held = None
            if event == "stop":
                return
            try:
                if event == "start":
                    self._start_job(arg)
                elif event == "done":
                    batch = [arg]
                    while len(batch) < DONE_BATCH:
                        try:
                            nxt = self._events.get_nowait()
                        except queue.Empty:
                            break
                        if nxt[0] != "done":
                            held = nxt
                            break
                        batch.append(nxt[1])
                    self._tasks_done(batch)
            except Exception:  # noqa: BLE001  (one bad event never stops the loop)
                log.exception("executor event %s failed", event)

    def _tasks_done(self, futures: list) -> None:
        """Handle the "done" events waiting in a row, in order, their records fetched together.

        DESIGN CHOICE: fetching a finished task's record is a round trip through the dask IO
        loop to the scheduler and the worker holding it (busy computing, and at a lower CPU
        priority); one at a time that was three quarters of the control thread's time with a
        large job running (py-spy), and every "start" of a new job queued behind it (small
        jobs waited seconds to be started). One gather for every record waiting costs about
        one round trip (benchmarks/load.py: small jobs' wait to start, p50 5.4 -> 1.9 s; their
        turnaround 10-12 -> 4.2 s); a record it could not fetch is fetched alone, as before.
        """
        finished = [f for f in futures if f.status == "finished"]
        records: dict = {}
        if len(finished) > 1:
            try:
                records = self.client.gather({f.key: f for f in finished}, errors="skip")
            except Exception:  # noqa: BLE001  (each is fetched alone below, with its own handling)
                log.debug("gathering %d records at once failed", len(finished), exc_info=True)
        jobs = {}
        for fut in futures:
            with self._lock:
                job_id = self._keys.get(fut.key, (None, None))[0]
            if job_id is not None:
                jobs[job_id] = None
            try:
                self._task_done(fut, records.get(fut.key))
            except Exception:  # noqa: BLE001  (one bad event never stops the others)
                log.exception("executor event done failed")
        for job_id in jobs:  # their finished tasks made room for more
            with self._lock:
                held = self._unsubmitted.get(job_id)
            if held is not None:
                try:
                    job = self.ledger.get(job_id)
                    if job is not None and job.status in ACTIVE:
                        self._submit(job_id, *held)
                except Exception:  # noqa: BLE001
                    log.exception("job %s: submitting more tasks failed", job_id)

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
                store.remove_chunk_records()
                self._new_queue(job_id, the_plan, set())
                # DESIGN CHOICE: the check tasks need no template, so they start while it is
                # written (0.12-0.17 s of metadata, 2-3 % of benchmarks/scaling.py's map on
                # two workers, during which the workers sat idle); chunk tasks wait for it
                self._submit(job_id, spec, the_plan, checks_only=True)
                self._templates.write(self.settings.stores, self.settings.storage_options_dict, job_id, job.spec,
                                      job.created, the_plan)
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
        done = self.ledger.chunks_done(job_id)
        self._new_queue(job_id, the_plan, done)
        level = self._levels.start(job_id, the_plan.levels, done)
        if level is not None and level != job.level:
            self.ledger.set_level(job_id, level)
        if job.status == "accepted":
            self.ledger.transition(job_id, "running")
        self._submit(job_id, spec, the_plan)

    def _new_queue(self, job_id: str, the_plan, done: set[int]) -> TaskQueue:
        """The job's :class:`TaskQueue` from ``done`` (its chunks the ledger records) and its
        tasks with the scheduler now: what its rounds of submission go on from."""
        with self._lock:
            queue = self._queues[job_id] = TaskQueue(the_plan, done, set(self._futures.get(job_id, {})))
        return queue

    def _window(self) -> int:
        """How many tasks of one job may be with the scheduler at once."""
        threads, asked = self._threads
        if time.monotonic() - asked > 30.0:
            try:
                threads = sum(self.workers().values())
            except Exception:  # noqa: BLE001  (reconnecting: the last answer stands)
                pass
            self._threads = (threads, time.monotonic())
        return max(SUBMIT_WINDOW, 4 * threads)

    def _submit(self, job_id: str, spec, the_plan, *, checks_only: bool = False) -> None:
        """Submit the job's tasks not yet done nor submitted, up to :meth:`_window` outstanding
        (``checks_only``: only its check tasks, before the job's template is written).

        DESIGN CHOICE: a large job's tasks go to the scheduler a window at a time, and one more
        each time one finishes. Submitting all 1437 tasks of benchmarks/load.py's large job at
        once kept the control thread and the dask IO loop (both in the API process) busy for
        seconds, and status requests meanwhile took 270-410 ms (p99 over the first 10 s, against
        84-112 ms after). A window of 4 tasks per worker thread keeps every worker fed; the
        ranks (priorities) count from the job's outstanding tasks, so the round-robin holds.

        DESIGN CHOICE: tasks go out in :attr:`worker.planning.Plan.order` (longest first), and
        a chunk task only once the check tasks of its points are done, instead of as a dask
        task depending on them. With dependencies the scheduler placed each chunk task on a
        worker when its checks finished, by its estimate of the workers' occupancy, and did not
        move it after: at the end of benchmarks/scaling.py's map one of two workers sat idle
        for 0.6 s of 5.6 s with a task queued on the other. Tasks without dependencies are
        queued by the scheduler and handed to whichever worker is free
        (``distributed.scheduler.worker-saturation``). The price: a chunk starts one round
        trip through this thread after its last check task, while the workers run the check
        tasks and chunks that are ready.

        What is done and what was submitted is the job's :class:`~service.task_queue.TaskQueue`
        (built at each start from the ledger), so a round costs what it submits, not the job's
        size (service/task_queue.py says what it cost before).
        """
        with self._lock:
            live = set(self._futures.get(job_id, {}))
            queue = self._queues.get(job_id)
        if queue is None:  # (every start builds one; a job cancelled meanwhile has none)
            queue = self._new_queue(job_id, the_plan, self.ledger.chunks_done(job_id))
        if not queue.left and not live and not checks_only:
            with self._lock:
                self._unsubmitted.pop(job_id, None)
            self._maybe_finish(job_id)
            return
        room = max(0, self._window() - len(live))
        # a task goes out once the tasks it depends on are done (recorded in the ledger): a
        # chunk task its check tasks, a stage task what it names
        missing = queue.take(room, live, checks_only)
        with self._lock:
            if queue.left > len(missing):
                self._unsubmitted[job_id] = (spec, the_plan)
            else:
                self._unsubmitted.pop(job_id, None)
        if not missing:
            return
        base = {"root": self.settings.stores, "storage_options": self.settings.storage_options_dict,
                "job_id": job_id, "spec": spec.dumps()}
        futures = {}
        # DESIGN CHOICE: a rank counts from the job's outstanding tasks (the round-robin between
        # jobs); in a job whose result comes in levels (a refined map), a task's rank is shifted
        # so that it never outranks a task of a coarser level submitted earlier and still out.
        # The scheduler keeps the priority a task was submitted with, and counted afresh the
        # level tasks submitted later ranked before the coarse level's last chunk: on a 256 x 256
        # Fig. 7 map (benchmarks/refine.py) that chunk, submitted first with rank 15, started at
        # 17 s behind level tasks of ranks from 6, and the coarse map, ready at 5 s with the
        # shift, waited for it. Other jobs are ranked as before.
        level_of = the_plan.level_of if the_plan.levels else None
        tier = self._tier(job_id)
        with self._lock:
            ranks = self._ranks.setdefault(job_id, {})
            for gone in [t for t in ranks if t not in live]:
                del ranks[gone]
            out = [(level_of(t), ranks[t] - queue.rank(t)) for t in live if t in ranks and t not in queue.done] \
                if level_of else []

        def shift(task: int) -> int:  # what keeps ``task`` ranked after the coarser levels' tasks still out
            return max([d for k, d in out if k < level_of(task)] + [0]) if level_of else 0

        for i in missing:
            rank = queue.rank(i) + shift(i)
            with self._lock:
                ranks[i] = rank
            key = task_key(job_id, i)
            fut = self.client.submit(run_chunk, {**base, "chunk": i}, key=key, pure=False,
                                     retries=self.settings.chunk_retries, priority=task_priority(rank, tier))
            futures[i] = fut
            queue.mark_submitted(i)
            with self._lock:
                self._keys[key] = (job_id, i)
        with self._lock:
            self._futures.setdefault(job_id, {}).update(futures)
        for fut in futures.values():
            fut.add_done_callback(self._on_done)
        if self.ledger.get(job_id).status not in ACTIVE:  # dismissed while submitting
            self.cancel(job_id)

    def _tier(self, job_id: str) -> int:
        """The priority tier of ``job_id``'s owner now (:func:`service.quotas.tiers`)."""
        try:
            job = self.ledger.get(job_id)
            return tiers(self.ledger.in_flight()).get(job.owner if job else None, 0)
        except Exception:  # noqa: BLE001  (priority is an optimisation only)
            log.warning("job %s: priority tier not found; tier 0", job_id, exc_info=True)
            return 0

    def _on_done(self, fut) -> None:  # runs in a client thread: only queue it
        self._events.put(("done", fut))

    def _task_done(self, fut, record: dict | None = None) -> None:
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
            if record is None:  # not fetched with others
                record = fut.result()
        except Exception:  # noqa: BLE001  (finished, but the scheduler went away before we fetched it)
            log.warning("job %s: the record of chunk %d could not be fetched; reconciling from the store", job_id, chunk)
            self.enqueue(job_id)  # the chunk's record is in the store (or the chunk is submitted again)
            return
        fut.release()
        kind = record.get("status")
        if kind == "done":
            new = self.ledger.record_chunk(job_id, chunk, record, computed=True)
        elif kind == "skipped":
            records = self.store(job_id).chunk_records().get(chunk) or [record]
            new = self.ledger.record_chunk(job_id, chunk, records[0], computed=False)
        else:  # dismissed under our feet: the ledger already says so
            return
        with self._lock:
            queue = self._queues.get(job_id)
        if queue is not None:
            queue.mark_done(chunk)
        level = self._levels.done(job_id, chunk) if new else None
        if level is not None:
            self.ledger.set_level(job_id, level)
        self._maybe_finish(job_id)

    def _maybe_finish(self, job_id: str) -> None:
        job = self.ledger.get(job_id)
        if job is not None and job.status == "running" and job.chunks_done >= job.n_chunks:
            if not self._mark_store(job_id, "successful"):
                self._fail(job_id, "every chunk was computed, but the result store could not be marked finished")
                return
            self.ledger.transition(job_id, "successful", f"done: {job.n_chunks} chunks")
            self._levels.forget(job_id)
            with self._lock:
                self._futures.pop(job_id, None)
                self._ranks.pop(job_id, None)
                self._queues.pop(job_id, None)

    def _finished_attrs(self, job_id: str, store: JobStore) -> dict:
        job = self.ledger.get(job_id)
        spec = ScanSpec.from_json(job.spec)
        return dict(spec.kind_obj.finished_attrs(spec, store))

    def _fail(self, job_id: str, message: str) -> None:
        job = self.ledger.get(job_id)
        if job is not None and job.status in ACTIVE:
            self._mark_store(job_id, "failed", message)
            self.ledger.transition(job_id, "failed", message)
        self._levels.forget(job_id)
        self.cancel(job_id)

    def _mark_store(self, job_id: str, status: str, message: str | None = None) -> bool:
        """Write the job's end into its store's attributes (``job_status``); False if it could not.

        DESIGN CHOICE: before the ledger's transition, so whoever sees the job successful (and
        opens its store) finds the store saying so too; a store that cannot say it (unwritable,
        or never written: a template that failed) is logged, and a job that cannot be marked
        successful fails rather than serve a store that still reads "running". A successful job's
        store also gains its kind's end attributes (:meth:`worker.kind_support.base.Kind.finished_attrs`)."""
        store = self.store(job_id)
        try:
            if store.has_template():
                attrs = self._finished_attrs(job_id, store) if status == "successful" else {}
                store.mark_finished(status, message, attrs=attrs)
                return True
        except Exception:  # noqa: BLE001  (an unwritable store: the caller decides)
            log.exception("job %s: could not mark its store %s", job_id, status)
        return False
