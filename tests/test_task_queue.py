"""service/task_queue.py: a job's rounds of submission, kept between rounds, choose and rank
exactly as recomputing them from the whole task order each round did (the executor's rule before
benchmarks/orchestration.py found it quadratic): the pending tasks in plan order, those ready
(check tasks; the others once their dependencies are done), up to the room, each ranked by the
tasks before it in the order that are not done."""

from __future__ import annotations

import random

import pytest

from service.task_queue import TaskQueue
from worker.planning import plan
from worker.spec import ScanSpec

import damping_map as M

CHECKED = {"axes": {"F": {"start": 0, "stop": 3, "num": 40}, "Omega": {"start": 0.8, "stop": 1.4, "num": 30}},
           "options": {"chunk_points": 64, "check_fraction": 0.3}}


def recomputed(the_plan, done: set[int], live: set[int], room: int, checks_only: bool):
    """The round as the executor computed it from scratch: (tasks to submit, their ranks, pending)."""
    order = the_plan.order
    pending = [i for i in order if i not in done and i not in live]
    missing = [i for i in pending if the_plan.is_check(i)
               or (not checks_only and all(k in done for k in the_plan.depends_on(i)))][:room]
    position = {i: n for n, i in enumerate(i for i in order if i not in done)}
    return missing, [position[i] for i in missing], len(pending), position


@pytest.mark.parametrize("request_", [CHECKED, M.inputs(41, 3, chunk_points=100)], ids=["checks", "levels"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rounds_choose_and_rank_as_recomputing_them_did(request_, seed):
    rng = random.Random(seed)
    the_plan = plan(ScanSpec.parse("lyapunov", request_))
    assert any(the_plan.depends_on(t) for t in range(the_plan.n_tasks))  # tasks that wait for others
    # a start that resumes: some tasks already done, in no order
    done = set(rng.sample(range(the_plan.n_tasks), the_plan.n_tasks // 5))
    live: set[int] = set()
    queue = TaskQueue(the_plan, done, live)
    checks_only, rounds = True, 0
    while len(done) < the_plan.n_tasks:
        room = rng.randint(0, 12)
        want, ranks, pending, position = recomputed(the_plan, done, live, room, checks_only)
        assert queue.left == pending
        got = queue.take(room, live, checks_only)
        assert got == want
        assert [queue.rank(t) for t in got] == ranks
        assert all(queue.rank(t) == position[t] for t in live)  # the live ones' too (levels' shift)
        for t in got:
            queue.mark_submitted(t)
        live |= set(got)
        for t in rng.sample(sorted(live), rng.randint(0, len(live))):  # some finish, in any order
            live.discard(t)
            done.add(t)
            queue.mark_done(t)
        checks_only = checks_only and rng.random() < 0.7  # the template is written after a while
        rounds += 1
        assert rounds < 10_000
    assert queue.left == 0 and queue.take(5) == []


def test_a_task_taken_but_not_submitted_is_offered_again():
    the_plan = plan(ScanSpec.parse("lyapunov", CHECKED))
    queue = TaskQueue(the_plan, ())
    first = queue.take(3)
    assert queue.take(3) == first  # not marked submitted (the submission failed): still pending
    queue.mark_submitted(first[0])
    again = queue.take(3)
    assert again[:2] == first[1:] and first[0] not in again
