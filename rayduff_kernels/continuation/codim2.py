"""Two-parameter continuation: a fold, period doubling or Neimark-Sacker point of a
period-p orbit followed through a second parameter, giving the curve in that parameter
plane on which the bifurcation happens.

Unknowns u = (x, v, first, second); equations: the orbit, Phi^p(z) - z = 0, and the
bifurcation's condition, its test function = 0 (det(M - I), det(M + I) or det(M) - 1,
normalised; :func:`.bifurcations.condition`): a minimally extended system of three
equations in four unknowns, followed by the same pseudo-arclength steps as a branch.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

from .arclength import Curve, Point, Segment, follow
from .bifurcations import change, condition, special_point
from .branch import _resolution, check_bounds, check_direction, check_values, exact_at, parameter_name
from .options import ContinuationOptions
from .results import BifurcationCurve, SpecialPoint
from .shooting import OrbitProblem, newton, steps_for
from .spectrum import multipliers, test_values

__all__ = ["continue_bifurcation"]

_KINDS = ("fold", "period_doubling", "neimark_sacker")


def continue_bifurcation(point: SpecialPoint, parameter: str, bounds: Sequence[float], *,
                         first_bounds: Sequence[float] | None = None, direction: int = 1, options=None,
                         values: Iterable[float] = ()) -> BifurcationCurve:
    """Follow the bifurcation ``point`` (a fold, period doubling or Neimark-Sacker point of a
    :class:`Branch`) through ``parameter``, the branch's own parameter varying with it.

    ``bounds`` = (lo, hi) for ``parameter``, ``first_bounds`` for the branch's parameter
    (default: unbounded); the curve stops where either leaves its range, with a last point
    on the bound. ``direction``: +1 to start with ``parameter`` increasing. ``values``:
    values of ``parameter`` at which curve points are located exactly
    (:attr:`BifurcationCurve.values_found`). A Neimark-Sacker curve stops where its
    multipliers become real, a strong resonance (double multiplier +1 or -1), located and
    labelled ``resonance_1_1`` or ``resonance_1_2`` in :attr:`BifurcationCurve.special_points`.

    Returns a :class:`BifurcationCurve`. Raises ``ValueError`` naming the field.
    """
    options = ContinuationOptions.coerce(options)
    if not isinstance(point, SpecialPoint) or point.kind not in _KINDS:
        raise ValueError(f"'point': must be a SpecialPoint of kind {', '.join(_KINDS)}")
    first = point.parameter
    second = parameter_name(parameter)
    if second == first:
        raise ValueError(f"'parameter': must differ from the point's own parameter {first!r}")
    lo, hi = check_bounds(bounds, second)
    lo1, hi1 = check_bounds(first_bounds, first, "first_bounds") if first_bounds is not None else (-math.inf, math.inf)
    direction = check_direction(direction)
    wanted = check_values(values)
    if not lo <= point.params[second] <= hi:
        raise ValueError(f"'bounds': the point's {second} = {point.params[second]} lies outside [{lo}, {hi}]")
    if not lo1 <= point.value <= hi1:
        raise ValueError(f"'first_bounds': the point's {first} = {point.value} lies outside [{lo1}, {hi1}]")

    if second == "Omega":
        n = steps_for(lo, options)
    elif first == "Omega" and math.isfinite(lo1):
        n = steps_for(lo1, options)
    else:
        n = point.steps_per_period
    problem = OrbitProblem(point.params, (first, second), point.period, n, options.escape_radius,
                           omega_ref=point.params["Omega"], scales=[options.parameter_scale] * 2)
    S = problem.scale
    extra = condition(problem, point.kind)
    u0 = np.array([point.x, point.v, point.value, point.params[second]])
    res = newton(problem, u0, A=np.array([[0.0, 0.0, 0.0, 1.0]]), b=np.array([S[3] * u0[3]]), extra=extra,
                 extra_tol=options.newton_tol, tol=options.newton_tol, max_iter=30, max_step=0.1)
    if res is None:
        raise ValueError(f"'point': its defining system does not converge at {n} steps per period")
    curve = Curve(problem, options, extra, options.newton_tol)
    start = curve.point(res, None, 0.0)
    if start is None:
        raise ValueError("'point': the curve's tangent is undefined there (a degenerate point)")
    start.tau = (1.0 if start.tau[3] * direction >= 0 else -1.0) * start.tau

    found: list[SpecialPoint] = []
    special: list[SpecialPoint] = []
    counter = [0]

    def valid(pt: Point) -> bool:
        return point.kind != "neimark_sacker" or test_values(pt.result.evaluation.M)[3] < 0.0

    def on_segment(seg: Segment) -> bool:
        index = counter[0]
        counter[0] += 1
        for value in wanted:
            if (seg.a.u[3] - value) * (seg.b.u[3] - value) <= 0.0 and seg.a.u[3] != value:
                pt = exact_at(curve, seg, 3, float(value), options.bifurcation_tol)
                if pt is not None:
                    found.append(special_point("value", problem, 3, pt, index, (pt, pt), options, None,
                                               pt.u[3] - value))
        if valid(seg.a) and not valid(seg.b):
            # the pair became real: a double multiplier +1 (1:1) or -1 (1:2 resonance)
            located = seg.locate(lambda q: test_values(q.result.evaluation.M)[3], options.bifurcation_tol)
            if located is not None:
                pt, ea, eb = located
                M = pt.result.evaluation.M
                label = "resonance_1_1" if M[0, 0] + M[1, 1] > 0 else "resonance_1_2"
                special.append(special_point(label, problem, 3, pt, index, (ea, eb), options, 3,
                                             test_values(M)[3]))
            return True
        return False

    def on_bound(seg: Segment, index: int, bound: float) -> Point | None:
        return exact_at(curve, seg, index, bound, options.bifurcation_tol)

    if np.any(wanted == u0[3]):
        found.append(special_point("value", problem, 3, start, 0, (start, start), options, None, 0.0))
    points, reason = follow(curve, start, bounds=[(3, lo, hi), (2, lo1, hi1)], on_segment=on_segment,
                            on_bound=on_bound, max_points=options.max_points, change=change)
    if reason == "bifurcation":
        reason = "invalid"
    found.sort(key=lambda p: p.s)
    m, p = len(points), problem.period
    evs = [pt.result.evaluation for pt in points]
    err, flag = _resolution(problem, points, options)
    return BifurcationCurve(
        kind=point.kind, parameters=(first, second), period=p, params=problem.params_at(points[0].u),
        steps_per_period=n, s=np.array([pt.s for pt in points]), values=np.array([pt.u[2:] for pt in points]),
        x=np.array([pt.u[0] for pt in points]), v=np.array([pt.u[1] for pt in points]),
        strobe=np.array([ev.strobe for ev in evs]).reshape(m, p, 2),
        amplitude=np.array([0.5 * (ev.xmax - ev.xmin) for ev in evs]),
        offset=np.array([0.5 * (ev.xmax + ev.xmin) for ev in evs]),
        multipliers=np.array([multipliers(ev.M) for ev in evs]).reshape(m, 2),
        newton_iterations=np.array([pt.result.iterations for pt in points], dtype=np.int16),
        valid=np.array([valid(pt) for pt in points]), step_error=err, resolved=flag,
        values_found=tuple(found), special_points=tuple(special), stop_reason=reason,
    )
