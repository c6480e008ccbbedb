"""One-parameter continuation of a period-p orbit: :func:`continue_orbit` follows the branch
through the seed in any model parameter by pseudo-arclength steps (:mod:`.arclength`),
through folds, and labels its bifurcations (:mod:`.bifurcations`) on the way.

One call follows one branch in one direction and is self-contained (numpy in, numpy out),
so a scan can run one call per branch, one task each.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

from ..model import get_field
from .arclength import Curve, Point, Segment, follow
from .bifurcations import change, detect, special_point
from .options import ContinuationOptions
from .results import BIFURCATION_KINDS, Branch, SpecialPoint
from .seeds import Seed
from .shooting import OrbitProblem, newton, steps_for
from .spectrum import multipliers

__all__ = ["continue_orbit"]


def parameter_name(name, what: str = "parameter") -> str:
    """The public name of a model parameter that can be continued; ``ValueError`` otherwise."""
    if not isinstance(name, str):
        raise ValueError(f"{what!r}: must be a parameter name, got {name!r}")
    try:
        field = get_field(name)
    except ValueError as exc:
        raise ValueError(f"{what!r}: {exc}") from None
    if field.name in ("x0", "v0"):
        raise ValueError(f"{what!r}: {field.name!r} is an initial condition, not a model parameter")
    return field.name


def check_bounds(bounds, name: str, what: str = "bounds") -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"{what!r}: must be two numbers (lo, hi), got {bounds!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"{what!r}: must be finite with lo < hi, got ({lo}, {hi})")
    if get_field(name).positive and lo <= 0.0:
        raise ValueError(f"{what!r}: {name} must stay > 0, got lo = {lo}")
    return lo, hi


def check_values(values, what: str = "values") -> np.ndarray:
    try:
        arr = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what!r}: must be numbers") from None
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what!r}: must be a one-dimensional list of finite numbers")
    return arr


def check_direction(direction) -> int:
    if direction not in (1, -1) or isinstance(direction, bool):
        raise ValueError(f"'direction': must be +1 or -1, got {direction!r}")
    return int(direction)


def exact_at(curve: Curve, seg: Segment, index: int, value: float, tol: float) -> Point | None:
    """The point of ``seg`` where u[index] = value: bracketed by the secant, then solved with
    u[index] fixed, its tangent oriented along the segment."""
    located = seg.locate(lambda p: p.u[index] - value, tol)
    if located is None:
        return None
    pt = located[0]
    S = curve.S
    A = np.zeros((1, curve.d))
    A[0, index] = 1.0
    extra_rows = curve.d - 3 - (0 if curve.extra is None else 1)
    if extra_rows:  # a curve with more free unknowns: keep the arclength hyperplane of pt too
        A = np.vstack([A, seg.a.tau])
    b = np.r_[S[index] * value, [seg.a.tau @ pt.su] * extra_rows]
    o = curve.options
    res = newton(curve.problem, pt.u, A=A, b=b, extra=curve.extra, extra_tol=curve.extra_tol, tol=o.newton_tol,
                 max_iter=o.newton_max_iter, max_step=seg.ds)
    if res is None:
        return pt
    out = curve.point(res, seg.a.tau, 0.0)
    if out is None:
        return pt
    out.u[index] = value  # exact, not (S*value)/S: the two differ in the last bit
    out.s = seg.a.s + float(np.linalg.norm(out.su - seg.a.su))
    return out


def continue_orbit(seed: Seed, parameter: str, bounds: Sequence[float], *, direction: int = 1, options=None,
                   stop_at: Iterable[str] = (), values: Iterable[float] = ()) -> Branch:
    """Follow the branch of period-``seed.period`` orbits through ``seed`` in ``parameter``.

    ``bounds`` = (lo, hi): the branch stops where the parameter leaves [lo, hi] (with a last
    point exactly on the bound); ``direction``: +1 to start with the parameter increasing,
    -1 decreasing (a seed from branch switching starts away from its bifurcation instead);
    ``options``: :class:`ContinuationOptions` or a mapping; ``stop_at``: bifurcation kinds
    after which to stop; ``values``: parameter values at which points are located exactly
    (every crossing; :attr:`Branch.values_found`).

    Returns a :class:`Branch`. Raises ``ValueError`` naming the field for bad input, or
    ``'seed'`` if the seed does not correct at the branch's steps per period.
    """
    options = ContinuationOptions.coerce(options)
    if not isinstance(seed, Seed):
        raise ValueError("'seed': must be a Seed (seed_from_state, seed_from_harmonic_balance, ...)")
    name = parameter_name(parameter)
    lo, hi = check_bounds(bounds, name)
    direction = check_direction(direction)
    wanted = check_values(values)
    stop_at = tuple(stop_at)
    for kind in stop_at:
        if kind not in BIFURCATION_KINDS:
            raise ValueError(f"'stop_at': unknown kind {kind!r}; known are {', '.join(BIFURCATION_KINDS)}")
    lam0 = seed.params[name]
    if not lo <= lam0 <= hi:
        raise ValueError(f"'bounds': the seed's {name} = {lam0} lies outside [{lo}, {hi}]")

    omega_min = lo if name == "Omega" else seed.params["Omega"]
    n = steps_for(omega_min, options)
    problem = OrbitProblem(seed.params, (name,), seed.period, n, options.escape_radius,
                           omega_ref=seed.params["Omega"], scales=[options.parameter_scale])
    S = problem.scale
    res = newton(problem, np.array([seed.x, seed.v, lam0]), A=np.array([[0.0, 0.0, 1.0]]), b=np.array([S[2] * lam0]),
                 tol=options.newton_tol, max_iter=max(20, options.newton_max_iter))
    if res is None:
        raise ValueError(f"'seed': no period-{seed.period} orbit near the seed at {n} steps per period")
    curve = Curve(problem, options)
    start = curve.point(res, None, 0.0)
    if start is None:
        raise ValueError("'seed': the branch's tangent is undefined there (a singular point)")
    ds0 = None
    if seed.direction is not None and seed.parameter == name:
        sign = 1.0 if start.tau @ (S * seed.direction) >= 0 else -1.0
        # DESIGN CHOICE: a switched branch starts with a step of the switching distance: the
        # structure it enters (the next doubling of a cascade) may be that small
        ds0 = float(np.linalg.norm(S * seed.direction))
    else:
        sign = 1.0 if start.tau[2] * direction >= 0 else -1.0
    start.tau = sign * start.tau

    bifurcations: list[SpecialPoint] = []
    found: list[SpecialPoint] = []
    counter = [0]

    def on_segment(seg: Segment) -> bool:
        index = counter[0]
        counter[0] += 1
        stop = False
        if options.detect == "all":
            new = detect(seg, problem, options, index)
            bifurcations.extend(new)
            stop = any(p.kind in stop_at for p in new)
        for value in wanted:
            if (seg.a.u[2] - value) * (seg.b.u[2] - value) <= 0.0 and seg.a.u[2] != value:
                pt = exact_at(curve, seg, 2, float(value), options.bifurcation_tol)
                if pt is not None:
                    found.append(special_point("value", problem, 2, pt, index, (pt, pt), options, None,
                                               pt.u[2] - value))
        return stop

    def on_bound(seg: Segment, index: int, bound: float) -> Point | None:
        return exact_at(curve, seg, index, bound, options.bifurcation_tol)

    if np.any(wanted == lam0):
        found.append(special_point("value", problem, 2, start, 0, (start, start), options, None, 0.0))
    points, reason = follow(curve, start, bounds=[(2, lo, hi)], on_segment=on_segment, on_bound=on_bound,
                            max_points=options.max_points, change=change, ds=ds0)
    found.sort(key=lambda p: p.s)
    return _branch(problem, points, reason, bifurcations, found, options)


def _branch(problem: OrbitProblem, points: list[Point], reason: str, bifurcations, found,
            options: ContinuationOptions) -> Branch:
    n, p = len(points), problem.period
    out = {
        "s": np.array([pt.s for pt in points]),
        "values": np.array([pt.u[2] for pt in points]),
        "x": np.array([pt.u[0] for pt in points]),
        "v": np.array([pt.u[1] for pt in points]),
        "strobe": np.array([pt.result.evaluation.strobe for pt in points]).reshape(n, p, 2),
        "amplitude": np.array([0.5 * (pt.result.evaluation.xmax - pt.result.evaluation.xmin) for pt in points]),
        "offset": np.array([0.5 * (pt.result.evaluation.xmax + pt.result.evaluation.xmin) for pt in points]),
        "multipliers": np.array([multipliers(pt.result.evaluation.M) for pt in points]).reshape(n, 2),
        "newton_iterations": np.array([pt.result.iterations for pt in points], dtype=np.int16),
        "tangent": np.array([pt.tau for pt in points]).reshape(n, 3),
    }
    out["stable"] = np.max(np.abs(out["multipliers"]), axis=1) < 1.0
    out["step_error"], out["resolved"] = _resolution(problem, points, options)
    return Branch(parameter=problem.free[0], period=p, params=problem.params_at(points[0].u),
                  steps_per_period=problem.n_steps, bifurcations=tuple(bifurcations), values_found=tuple(found),
                  stop_reason=reason, **out)


def _resolution(problem: OrbitProblem, points: list[Point], options: ContinuationOptions):
    """Per point: the scaled distance to the solution set at half the RK4 step, estimated by
    one minimum-norm Newton step from the point (DESIGN CHOICE: minimum norm, so the
    estimate stays finite at folds, where the shift at fixed parameter is undefined)."""
    n = len(points)
    err = np.full(n, np.nan)
    flag = np.full(n, -1, dtype=np.int8)
    if options.check != "all":
        return err, flag
    S = problem.scale
    for i, pt in enumerate(points):
        r2 = problem.fine_residual(pt.u)
        if r2 is None:
            flag[i] = 0
            err[i] = math.inf
            continue
        J = pt.result.evaluation.jac[:2] * S[:2, None] / S[None, :]
        # minimum-norm solution of J delta = -r: delta = -J^T (J J^T)^-1 r (J has full rank 2
        # on a regular branch, folds included)
        try:
            delta = -J.T @ np.linalg.solve(J @ J.T, r2 * S[:2])
        except np.linalg.LinAlgError:
            delta = np.full(J.shape[1], np.inf)
        err[i] = float(np.linalg.norm(delta))
        flag[i] = 1 if err[i] <= options.resolution_tol else 0
    return err, flag
