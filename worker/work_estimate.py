"""How much a job computes, in point-periods, estimated from its plan before anything runs.

A point-period is one trajectory integrated over one forcing period. A job's estimate is the
points its plan computes (each chunk point once, each check point twice: a check runs at half
the step) times the most forcing periods one of them may be integrated for, by its options:

* ``duration`` fixed, or a kind with no ``duration`` (trajectory): ``warmup_periods`` +
  ``transient_periods`` + ``periods``;
* ``duration`` adaptive: the longest an orbit may run, ``max_transient_periods`` + ``periods``,
  or ``chaos_confirm_periods`` if that is longer.

It decides only whether a job may be answered at once (:mod:`service.sync_execution`), never a
result. DESIGN CHOICE: an upper bound from the options rather than a guess of the typical case,
so a job called small is small however its orbits behave. A kind that integrates no stated
number of periods (continuation, bifurcation_curve, amplitude: Newton iterations, harmonic
balance) and a plan with stage tasks (a refined map's levels, an attractor merge: work the
options do not bound) have no estimate (None), and are never called small.
"""

from __future__ import annotations

import math

__all__ = ["point_periods"]


def _periods_per_point(options) -> int | None:
    if "periods" not in options or "transient_periods" not in options:
        return None
    fixed = options.get("warmup_periods", 0) + options["transient_periods"] + options["periods"]
    if options.get("duration", "fixed") == "fixed":
        return int(fixed)
    return int(max(options["max_transient_periods"] + options["periods"], options["chaos_confirm_periods"]))


def point_periods(spec, plan) -> int | None:
    """The job's estimated work in point-periods (module docstring), or None if it has none."""
    periods = _periods_per_point(spec.options)
    if periods is None or plan.stages:
        return None
    points = math.prod(plan.shape) + 2 * sum(len(part) for part in plan.checks)
    return points * periods
