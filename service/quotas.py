"""Fair shares and budgets: a job's compute estimate in trajectory-periods, the per-job budget, the
per-user quota of compute in flight, and the dask priority tier of each user's tasks.

**The estimate** (:func:`estimate_periods`) is what the planner would have the workers integrate,
in forcing periods summed over every trajectory, from the request alone (nothing is planned or
written to get it): each grid point runs at most ``transient_periods + periods`` (duration
fixed) or ``max(max_transient_periods + periods, chaos_confirm_periods)`` (adaptive: the most
a trajectory may run), and a point of the resolution check runs again at half the step, which
the planner counts as twice a chunk point (:mod:`worker.planning`, ``Plan.cost``;
:mod:`worker.checks`): ``check_fraction`` of the points for ``check = sample``, all of them
for ``all``. It is an upper bound: adaptive trajectories mostly settle far sooner.

**The limits** (settings): ``max_job_periods`` per job (413 ``over-budget``) and
``max_user_periods`` of a user's jobs accepted or running together (429 ``over-quota``, with
``Retry-After``: their jobs ending frees it). Both problems name the limit and the estimate
(members ``limit``, ``estimate``, ``inFlight``, ``unit``). They are checked after a request
missed the result cache (a served job computes nothing) and before its job is planned, recorded
or queued.

**The priority tier** (:func:`tiers`): users with jobs in flight, ordered by their compute in
flight (least first); the executor lowers each task's dask priority by its owner's tier, so
every task of a user with less in flight runs before any queued task of one with more, and the
jobs of one user share round-robin as before (:func:`service.executor.task_priority`).
"""

from __future__ import annotations

import math
from typing import Mapping

from service.problems import Problem
from worker.checks import pooled

__all__ = ["UNIT", "estimate_periods", "check_budget", "tiers"]

UNIT = "trajectory-periods"


def _per_trajectory(options) -> int:
    if options.duration == "fixed":
        return int(options.transient_periods) + int(options.periods)
    return max(int(options.max_transient_periods) + int(options.periods), int(options.chaos_confirm_periods))


def estimate_periods(spec) -> int:
    """The job's compute, in trajectory-periods (an upper bound; the module says how)."""
    options = spec.scan_options
    checked = 0.0
    if pooled(spec):
        checked = 1.0 if options.check == "all" else float(options.check_fraction)
    return int(math.ceil(spec.n_points * (1.0 + 2.0 * checked) * _per_trajectory(options)))


def check_budget(estimate: int, in_flight: int, *, max_job: int, max_user: int, user: str) -> None:
    """Refuse a job of ``estimate`` over the per-job budget (413) or over ``user``'s quota given
    ``in_flight`` (429); nothing otherwise."""
    extra = {"estimate": estimate, "unit": UNIT, "field": "inputs"}
    if estimate > max_job:
        raise Problem(413, f"inputs: the job would integrate about {estimate:,} {UNIT} (points x periods), "
                           f"more than this service's budget of {max_job:,} per job: scan fewer points or "
                           "fewer periods", type="over-budget", title="Over the budget of a job", limit=max_job,
                      **extra)
    if in_flight + estimate > max_user:
        raise Problem(429, f"inputs: {user}'s jobs accepted or running already take about {in_flight:,} {UNIT}; "
                           f"this one's {estimate:,} more would pass the quota of {max_user:,} a user may have "
                           "in flight: retry when some have ended", type="over-quota", title="Over the quota",
                      limit=max_user, inFlight=in_flight, headers={"Retry-After": "30"}, **extra)


def tiers(in_flight: Mapping[str | None, int]) -> dict[str | None, int]:
    """Owner → priority tier: the number of owners with strictly less compute in flight."""
    loads = sorted(in_flight.values())
    return {owner: sum(1 for v in loads if v < load) for owner, load in in_flight.items()}
