"""Which progressive level of each running job is done (a refined map's levels), counted as its tasks finish.

A job whose plan has levels (:attr:`worker.planning.Plan.levels`) shows the finest level whose
every task, and every coarser level's, is done: its store then reads as a complete map on that
level's lattice. :class:`LevelCounter` keeps, per such job, how many tasks of each level are
done, and says when the count of done levels changes; the executor then records it in the
ledger (:meth:`service.ledger.Ledger.set_level`), so ``GET /jobs/{id}`` reads it from the job's
row with everything else.

DESIGN CHOICE: counted in the executor's control thread as each task is recorded (one integer
per task, one ledger write per level), not derived at each status request from the chunk rows:
that would take a query over a job's task numbers on the hottest path of the service (every
client polls it), and the level a job reached can only grow while its tasks are recorded.
"""

from __future__ import annotations

import threading
from typing import Iterable

__all__ = ["LevelCounter"]


class LevelCounter:
    """Per job: the level of each task number, the tasks done per level, the levels done."""

    def __init__(self):
        self._jobs: dict[str, tuple[dict[int, int], list[int], list[int]]] = {}
        self._lock = threading.Lock()

    def start(self, job_id: str, levels: tuple[tuple[int, ...], ...], done: Iterable[int]) -> int | None:
        """Begin counting ``job_id`` (``levels``: the task numbers of each level) with the tasks
        ``done`` already; return its levels done (None for a job of no levels)."""
        if not levels:
            with self._lock:
                self._jobs.pop(job_id, None)
            return None
        level_of = {task: k for k, tasks in enumerate(levels) for task in tasks}
        counts = [0] * len(levels)
        for task in set(done):
            if task in level_of:
                counts[level_of[task]] += 1
        with self._lock:
            self._jobs[job_id] = (level_of, counts, [len(t) for t in levels])
        return self._complete(counts, [len(t) for t in levels])

    def done(self, job_id: str, task: int) -> int | None:
        """Count task ``task`` of ``job_id`` done (once per task: call it when the ledger
        recorded it for the first time); return the job's levels done if that changed them."""
        with self._lock:
            entry = self._jobs.get(job_id)
            if entry is None or task not in entry[0]:
                return None
            level_of, counts, sizes = entry
            before = self._complete(counts, sizes)
            counts[level_of[task]] += 1
            after = self._complete(counts, sizes)
        return after if after != before else None

    def forget(self, job_id: str) -> None:
        with self._lock:
            self._jobs.pop(job_id, None)

    @staticmethod
    def _complete(counts: list[int], sizes: list[int]) -> int:
        """How many levels, coarsest first, have every task done."""
        n = 0
        while n < len(sizes) and counts[n] >= sizes[n]:
            n += 1
        return n
