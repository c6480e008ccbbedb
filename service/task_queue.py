"""What the executor knows of one started job's tasks between its rounds of submission.

:class:`TaskQueue` holds, for one start of a job (:meth:`service.executor.Executor._start_job`
builds it from the ledger), the tasks recorded done and those submitted, in the plan's order
(:attr:`worker.planning.Plan.order`), so that each round of :meth:`Executor._submit` costs what it
submits, not what the job holds:

* :meth:`take`: the next tasks to submit, in order, each one whose tasks it depends on are done;
* :meth:`rank`: a task's place among the job's tasks not done (the round-robin rank its dask
  priority is made of, :func:`service.executor.task_priority`);
* :attr:`left`: how many tasks are neither done nor submitted.

DESIGN CHOICE: each round read the job's every chunk row from the ledger and walked the
whole task order three times (the tasks pending, those ready, the ranks), once per batch of
finished tasks: at 10^5 tasks (a 10^8-point map in 1024-point chunks) that was 0.24-0.9 s of the
API process's CPU (under the GIL, beside the requests and the embedded scheduler) per round, by
the machine's load, O(tasks^2) over the job (benchmarks/orchestration.py, ``round_ms_before``;
a round from the queue: 0.4 ms at every size). Here a round
walks the order from the first task not yet handed out and counts the done tasks before a
task from a sorted list of those done out of order; the ledger is read once per start.
"""

from __future__ import annotations

from bisect import bisect_left, insort
from typing import Collection, Iterable

__all__ = ["TaskQueue"]


class TaskQueue:
    """The tasks of one started job: which are done, which were submitted, in plan order."""

    def __init__(self, the_plan, done: Iterable[int], live: Collection[int] = ()):
        self.plan = the_plan
        self.order = the_plan.order
        self._index = {t: k for k, t in enumerate(self.order)}
        self.done: set[int] = {t for t in done if t in self._index}
        self._handled: set[int] = set(live) | self.done  # done or submitted
        self._cursor = 0  # every task of order[:cursor] is done or submitted
        positions = sorted(self._index[t] for t in self.done)
        prefix = 0
        while prefix < len(positions) and positions[prefix] == prefix:
            prefix += 1
        self._prefix = prefix  # every task of order[:prefix] is done
        self._later = positions[prefix:]  # the order positions of the other done tasks, sorted

    @property
    def left(self) -> int:
        """Tasks neither done nor submitted."""
        return len(self.order) - len(self._handled)

    def mark_done(self, task: int) -> None:
        """``task`` is recorded done (in the ledger)."""
        if task in self.done or task not in self._index:
            return
        self.done.add(task)
        self._handled.add(task)
        insort(self._later, self._index[task])
        run = 0  # how many of the sorted positions continue the prefix
        while run < len(self._later) and self._later[run] == self._prefix + run:
            run += 1
        if run:
            del self._later[:run]
            self._prefix += run

    def mark_submitted(self, task: int) -> None:
        self._handled.add(task)

    def rank(self, task: int) -> int:
        """How many tasks before ``task`` in the plan's order are not done."""
        k = self._index[task]
        done_before = k if k <= self._prefix else self._prefix + bisect_left(self._later, k)
        return k - done_before

    def ready(self, task: int, checks_only: bool = False) -> bool:
        """Whether ``task`` may be submitted now: a check task always, another once the tasks it
        depends on are done (not while ``checks_only``: the job's template is not written yet)."""
        if self.plan.is_check(task):
            return True
        return not checks_only and all(k in self.done for k in self.plan.depends_on(task))

    def take(self, room: int, live: Collection[int] = (), checks_only: bool = False) -> list[int]:
        """Up to ``room`` tasks to submit, in order: neither done, submitted nor ``live``, and
        :meth:`ready`. They are not marked submitted (:meth:`mark_submitted`, once they are)."""
        out: list[int] = []
        k, advancing = self._cursor, True
        while k < len(self.order) and len(out) < room:
            task = self.order[k]
            if task in self._handled or task in live:
                if advancing:  # the cursor passes only what is handed out already
                    self._cursor = k + 1
            else:
                advancing = False
                if self.ready(task, checks_only):
                    out.append(task)
            k += 1
        return out
