"""What a dask worker runs: one task of one job (a chunk, a check part, or a stage task of its kind).

:func:`run_chunk` checks whether the task is already done (then it only reports so) or the
job dismissed, computes the chunk's block with the kernels (stopping at a block boundary if
the job is dismissed meanwhile), writes its region of the store and then the task record.
A check task (:mod:`worker.checks`) writes its check record instead of a region.
It returns a small JSON-able record that the service puts in its ledger.

The kernels are imported once per worker process (module import; numba's on-disk cache
means they are not recompiled either); :func:`warm_kernels` compiles or loads them all, here and
now (the image build calls it; the service's worker plugin runs :mod:`worker.warmup` beside
each worker instead, so that a worker joins its cluster at once).
"""

from __future__ import annotations

import functools
import os
import socket
import time
import uuid
from collections import OrderedDict
from typing import Any, Mapping

import numpy as np

import rayduff_kernels  # noqa: F401  (imported once per worker process)

from . import checks
from .planning import plan
from .refinement import COMPUTED
from .spec import ScanSpec
from .store import JobStore
from .template import regions
from .types import CHUNK_PART
from .warmup import warm_all

__all__ = ["run_chunk", "spec_of", "ChunkTask", "warm_kernels", "STOP_CHECK_SECONDS"]

#: Dismissal is checked at every block boundary, but the store at most this often.
STOP_CHECK_SECONDS = 0.5

ChunkTask = Mapping[str, Any]  # {"root", "storage_options", "job_id", "spec" (JSON str), "chunk"}


@functools.lru_cache(maxsize=64)
def spec_of(spec_json: str) -> ScanSpec:
    """The :class:`ScanSpec` of a task's spec JSON (parsed once per worker process)."""
    return ScanSpec.from_json(spec_json)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"local:{os.getpid()}"


def _gone(store: JobStore, needs_template: bool) -> bool:
    """Whether the job was dismissed (or, for a chunk task, its result store removed)."""
    return store.is_dismissed() or (needs_template and not store.has_template())


def _stopper(store: JobStore, needs_template: bool = True):
    last = [0.0, False]

    def should_stop() -> bool:
        now = time.monotonic()
        if not last[1] and now - last[0] >= STOP_CHECK_SECONDS:
            last[0] = now
            last[1] = _gone(store, needs_template)
        return last[1]

    return should_stop


def run_chunk(task: ChunkTask) -> dict[str, Any]:
    """Compute and store task ``task["chunk"]`` of job ``task["job_id"]``; return its record.

    Task numbers are the plan's: a chunk, a check part, or a stage task of the kind
    (:meth:`worker.planning.Plan.depends_on` says what must run first; the service submits a
    task once that is done, and what it computed is read from the store).
    ``status`` of the returned dict: ``"done"`` (computed now), ``"skipped"`` (a record
    already existed: nothing computed) or ``"dismissed"`` (the job was dismissed; nothing
    written).
    """
    job_id, chunk = task["job_id"], int(task["chunk"])
    store = JobStore(task["root"], job_id, task.get("storage_options"))
    base = {"job_id": job_id, "chunk": chunk}
    if store.is_done(chunk):
        return {**base, "status": "skipped"}
    spec = spec_of(task["spec"])
    the_plan = plan(spec)
    is_check = the_plan.is_check(chunk)  # check tasks run while the template is written: none needed
    should_stop = _stopper(store, needs_template=not is_check)
    if should_stop():
        return {**base, "status": "dismissed"}
    started = time.time()
    if the_plan.is_stage(chunk):
        points = spec.kind_obj.run_stage_task(spec, the_plan.stage(chunk), store, should_stop)
        if points is None or _gone(store, True):
            return {**base, "status": "dismissed"}
    elif is_check:
        indices = the_plan.check_part(chunk)
        data = checks.compute_check(spec, indices, the_plan.shape, should_stop)
        if data is None or _gone(store, False):
            return {**base, "status": "dismissed"}
        store.write_check(chunk - the_plan.n_chunks, data)
        points = int(indices.size)
    else:
        block = the_plan.block(chunk)
        extra = {}
        if checks.pooled(spec):
            extra["fine"] = _fine_lookup(store, the_plan, chunk)
        if spec.kind_obj.reads_jobs:  # another job's result, on the same data root
            extra["open_job"] = lambda job_id: JobStore(task["root"], job_id, task.get("storage_options")).open_dataset()
        data = spec.kind_obj.compute_chunk(spec, block, should_stop, **extra)
        if data is None or _gone(store, True):
            return {**base, "status": "dismissed"}
        part = data.pop(CHUNK_PART, None)
        if part is not None:  # what a stage task reads: stored before the region (so a recorded chunk has it)
            store.write_part(chunk, part)
        store.write_region(data, regions(spec, block), last=spec.kind_obj.marker)
        # a refined map's chunk task computes its coarse lattice only
        points = int(np.sum(data[COMPUTED] == 1)) if COMPUTED in data else int(the_plan_points(block))
    record = {
        **base,
        "run": uuid.uuid4().hex,
        "worker": _worker_name(),
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "started": started,
        "finished": time.time(),
        "points": points,
    }
    store.mark_done(chunk, record)
    if store.is_dismissed():  # dismissed while writing: leave nothing behind
        store.remove_result()
        return {**base, "status": "dismissed"}
    return {**record, "status": "done"}


#: Check records read by this worker process, (job folder, part) → arrays: the chunk tasks of
#: one region of the grid share check parts, and a record never changes once written.
_CHECK_CACHE: "OrderedDict[tuple[str, int], dict]" = OrderedDict()


def _read_check(store: JobStore, part: int) -> dict:
    key = (f"{store.fs.protocol}:{store.path}", part)
    hit = _CHECK_CACHE.get(key)
    if hit is None:
        hit = _CHECK_CACHE[key] = store.read_check(part)
        while len(_CHECK_CACHE) > 128:
            _CHECK_CACHE.popitem(last=False)
    return hit


def _fine_lookup(store: JobStore, the_plan, chunk: int):
    """The half-step outcomes of chunk ``chunk``'s checked points, from its check tasks' records."""

    def lookup(indices):
        records = {}
        for task in the_plan.checks_of(chunk):
            try:
                records[task] = _read_check(store, task - the_plan.n_chunks)
            except FileNotFoundError:
                raise RuntimeError(
                    f"chunk {chunk} ran before its check task {task} was stored (tasks must run after "
                    f"their check tasks)"
                ) from None
        return checks.fine_for(indices, records)

    return lookup


def the_plan_points(block: Mapping[str, slice]) -> int:
    n = 1
    for s in block.values():
        n *= s.stop - s.start
    return n


def warm_kernels() -> None:
    """Compile (or load from numba's cache) every runner, here and now (:func:`worker.warmup.warm_all`)."""
    warm_all()
