"""A dask worker preload, for tests only: chunk tasks that raise, or pause between their two writes.

A test starts a server with :func:`server_env` (``faults``: a JSON object or a list of them,
``{"param": NAME, "value": V, "chunk": K, "fail_first": N, "log": PATH}``): in every worker
process, chunk ``K`` of every job whose fixed parameter ``NAME`` equals ``V`` raises
``RuntimeError`` (only its first ``N`` attempts when ``fail_first`` is given; attempts are
counted as lines appended to ``log``, which every worker process shares). With
``"pause_after_write": S`` instead, nothing is raised: the task appends a line to ``log`` and
sleeps ``S`` seconds between writing its region and recording it (a dismissal then finds it
past its last check, with its record still to write).

It wraps, in the worker process only, :func:`worker.tasks.run_chunk` (the function the service
submits, found by name when a task arrives) and :meth:`worker.store.JobStore.mark_done` (the
record written after the region). Nothing of this is in production code.
"""

from __future__ import annotations

import functools
import json
import os
import time
from pathlib import Path

ENV = "RAYDUFF_TEST_FAULTS"


def server_env(faults) -> dict[str, str]:
    """Environment of a server whose workers inject ``faults`` (see the module notes)."""
    return {"DASK_DISTRIBUTED__WORKER__PRELOAD": json.dumps([str(Path(__file__).resolve())]),
            ENV: json.dumps(faults)}


def _faults() -> list[dict]:
    raw = os.environ.get(ENV)
    if not raw:
        return []
    faults = json.loads(raw)
    return faults if isinstance(faults, list) else [faults]


def _matching(task, pause: bool) -> dict | None:
    from worker.tasks import spec_of

    chunk = int(task["chunk"])
    for fault in _faults():
        if (int(fault["chunk"]) == chunk and spec_of(task["spec"]).params.get(fault["param"]) == float(fault["value"])
                and ("pause_after_write" in fault) == pause):
            return fault
    return None


def _raise_if_told(task) -> None:
    fault = _matching(task, pause=False)
    if fault is None:
        return
    chunk = int(task["chunk"])
    log = fault.get("log")
    attempt = 1
    if log:
        with open(log, "a+") as f:
            f.seek(0)
            attempt = len(f.readlines()) + 1
            f.write(f"{chunk} {os.getpid()}\n")
    limit = fault.get("fail_first")
    if limit is None or attempt <= int(limit):
        raise RuntimeError(f"injected fault in chunk {chunk} (attempt {attempt})")


def dask_setup(dask_worker) -> None:  # noqa: D401  (the preload hook distributed calls)
    if not _faults():
        return
    from worker import store, tasks

    if getattr(tasks.run_chunk, "_faulty", False):
        return
    run_original, mark_original = tasks.run_chunk, store.JobStore.mark_done
    current: dict = {}

    @functools.wraps(run_original)
    def run_chunk(task):
        _raise_if_told(task)
        current["task"] = task
        try:
            return run_original(task)
        finally:
            current.pop("task", None)

    @functools.wraps(mark_original)
    def mark_done(self, chunk, record):
        task = current.get("task")
        fault = _matching(task, pause=True) if task is not None else None
        if fault is not None:
            if fault.get("log"):
                with open(fault["log"], "a") as f:
                    f.write(f"{chunk} {os.getpid()} paused\n")
            time.sleep(float(fault["pause_after_write"]))
        return mark_original(self, chunk, record)

    run_chunk._faulty = True
    tasks.run_chunk = run_chunk
    store.JobStore.mark_done = mark_done
