"""Bifurcations of period-p orbits along a branch: detection by sign changes of test
functions, location by a bracketing secant, confirmation, relocation at half the RK4 step,
and branch switching at a period doubling (so that a cascade can be followed).

Test functions (:mod:`.spectrum`), evaluated at every point from its monodromy matrix M and
unit tangent t (t_par: the parameter's component):

- fold: det(M - I) changes sign and so does t_par (the parameter turns);
- branch point: the orientation sign(det(M - I) * t_par) changes. With J = [M - I | g] the
  tangent is sigma*c/|c|, c the vector of J's cofactors (c_par = det(M - I)) and sigma = +-1
  chosen by continuity; c vanishes at a simple branch point and sigma flips there, nowhere
  else. So along a branch on which det(M - I) changes sign, t_par keeps its sign (+1 without
  a turn), and along one on which det(M - I) keeps its sign (the other branch of a
  pitchfork), t_par changes sign (a turn with a multiplier touching +1): both are branch
  points, located on the zero of whichever of the two changes sign;
- period doubling: det(M + I) changes sign;
- Neimark-Sacker: det(M) - 1 changes sign and the multipliers are a complex pair at the
  located point (a real pair with det(M) = 1 is a neutral saddle and is not reported).

Branch points are bracketed to the same tolerance, but their state is less certain: the
Jacobian has rank one there, so points and tangents near it are only as good as the Newton
residual over the distance to it (measured on a symmetric pitchfork: the two branches'
locations agree to 1.4e-8 in the parameter, 5e-5 in x; tests/test_continuation_bifurcations.py).

Each is located to ``options.bifurcation_tol`` in arclength (:meth:`.arclength.Segment.locate`)
on the zero of its test function (det(M - I) for folds and branch points). With ``check``
set, the point is then solved again at twice the steps per period from its minimally
extended system (the orbit equations plus the test function, in (x, v, parameter)), and the
parameter's shift is its ``step_error``.
"""

from __future__ import annotations

import math

import numpy as np

from .arclength import Curve, Point, Segment
from .options import ContinuationOptions
from .results import SpecialPoint
from .seeds import Seed
from .shooting import Evaluation, OrbitProblem, newton
from .spectrum import TEST_NAMES, multipliers, test_values

__all__ = ["switch_period_doubling", "condition", "CONDITIONS"]

#: the test function whose zero defines each bifurcation (index into spectrum.test_values)
CONDITIONS = {"fold": 0, "branch_point": 0, "period_doubling": 1, "neimark_sacker": 2}

_FD_STEP = 1e-5
# DESIGN CHOICE: a period-2p orbit found by switching must still have its multiplier within
# 0.25 of +1 (where it is born), else the switching distance is halved (up to 20 times): in
# the Fig. 1 (gamma = -1) cascade a distance of 1e-3 from the period-16 doubling already
# lies past the period-32 orbit's own doubling (multiplier -2.5).
_SWITCH_NEAR_ONE = 0.25
_SWITCH_TRIES = 20  # scaled step of the central differences of the test function (see condition)


#: names of the entries of :func:`tests`
_NAMES = TEST_NAMES + ("tangent's parameter component",)


def tests(point: Point, par: int) -> np.ndarray:
    """Test values of a point, cached on it: spectrum.test_values and t_par last."""
    if "tests" not in point.cache:
        point.cache["tests"] = np.r_[test_values(point.result.evaluation.M), point.tau[par]]
    return point.cache["tests"]


def change(a: Point, b: Point) -> float:
    """Largest change of the normalised test functions between two points (step control)."""
    return float(np.max(np.abs(_normalised_all(a) - _normalised_all(b))))


def _normalised_all(point: Point) -> np.ndarray:
    if "normalised" not in point.cache:
        M = point.result.evaluation.M
        tr = M[0, 0] + M[1, 1]
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        point.cache["normalised"] = test_values(M)[:3] / math.sqrt(1.0 + tr * tr + det * det)
    return point.cache["normalised"]


def _normalised(M: np.ndarray, which: int) -> float:
    """The test function divided by sqrt(1 + tr^2 + det^2): smooth, and of order one
    whatever the size of M (for a period-p orbit M is a product of p matrices)."""
    tr = M[0, 0] + M[1, 1]
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return float(test_values(M)[which] / math.sqrt(1.0 + tr * tr + det * det))


def condition(problem: OrbitProblem, kind: str):
    """The bifurcation condition of ``kind`` as an extra equation for
    :func:`.shooting.newton`: its (normalised) test function and gradient in u.

    DESIGN CHOICE: the gradient is a central difference of the exact monodromy matrix (two
    evaluations per unknown, scaled step 1e-6). The step must be small beside the scale on
    which the multipliers change and large beside rounding; for low periods both hold (period
    1: truncation ~1e-12, rounding ~1e-10 relative). It fails deep in a period-doubling
    cascade, whose structures shrink by 4.67 per doubling (see :func:`relocate`), so
    two-parameter curves are meant for low periods.
    It only enters the Newton matrix, not the residual, so the solution satisfies the
    condition to the Newton tolerance whatever the difference's error; Newton converges
    linearly at a rate of that error instead of quadratically.
    """
    which = CONDITIONS[kind]
    S = problem.scale

    def extra(u: np.ndarray, ev: Evaluation):
        value = _normalised(ev.M, which)
        grad = np.empty(u.size)
        for j in range(u.size):
            h = _FD_STEP / S[j]
            up, um = u.copy(), u.copy()
            up[j] += h
            um[j] -= h
            ep = problem.evaluate(up, derivatives=False)
            em = problem.evaluate(um, derivatives=False)
            if ep is None or em is None:
                grad[j] = np.nan
                continue
            grad[j] = (_normalised(ep.M, which) - _normalised(em.M, which)) / (2.0 * h)
        return np.array([value]), grad[None, :]

    return extra


def special_point(kind: str, problem: OrbitProblem, par_index: int, pt: Point, index: int, ends: tuple[Point, Point],
                  options: ContinuationOptions, test_index: int | None, test_value: float) -> SpecialPoint:
    """A :class:`SpecialPoint` of ``kind`` at ``pt`` (no half-step check: see :func:`relocate`)."""
    ev = pt.result.evaluation
    name = problem.free[par_index - 2]
    return SpecialPoint(
        kind=kind, parameter=name, value=float(pt.u[par_index]), x=float(pt.u[0]), v=float(pt.u[1]),
        period=problem.period, strobe=ev.strobe.copy(), multipliers=multipliers(ev.M), s=float(pt.s), index=index,
        test_function=_NAMES[test_index] if test_index is not None else f"{name} - value",
        test_value=float(test_value),
        bracket=np.array([ends[0].u[par_index], ends[1].u[par_index]]), tolerance=options.bifurcation_tol,
        step_error=math.nan, resolved=-1, steps_per_period=problem.n_steps, params=problem.params_at(pt.u),
    )


def relocate(problem: OrbitProblem, which: int, pt: Point, options: ContinuationOptions) -> float:
    """The parameter value of the zero of test ``which`` (an index into :func:`tests`) near ``pt`` on the branch
    at twice the steps per period; NaN if it cannot be bracketed there.

    DESIGN CHOICE: the zero is located along the fine branch exactly as on the coarse one
    (a segment through pt's hyperplane, widened by 4 until the test function changes sign,
    then the bracketing secant) rather than by Newton on the minimally extended system: its
    Jacobian needs second derivatives of the map, and central differences of those are
    useless at the later doublings of a cascade (period 32 of the Fig. 1 cascade: the third
    derivatives of M are so large that Newton converged at rate 0.8).
    """
    curve = Curve(problem.with_steps(2 * problem.n_steps), options)
    tau = pt.tau
    delta = max(100.0 * options.bifurcation_tol, 1e-7)
    for _ in range(8):
        anchor = pt.su - delta * tau
        res = curve.correct(pt.u - delta * tau / curve.S, tau, anchor, max_step=4.0 * delta)
        a = curve.point(res, tau, 0.0) if res is not None else None
        if a is None:
            return math.nan
        res = curve.correct(a.u + 2.0 * delta * a.tau / curve.S, a.tau, a.su + 2.0 * delta * a.tau,
                            max_step=4.0 * delta)
        b = curve.point(res, a.tau, 0.0) if res is not None else None
        if b is None:
            return math.nan
        fa, fb = tests(a, 2)[which], tests(b, 2)[which]
        if fa * fb <= 0.0:
            located = Segment(curve, a, b, 2.0 * delta).locate(lambda q: tests(q, 2)[which],
                                                                options.bifurcation_tol)
            return float(located[0].u[2]) if located is not None else math.nan
        delta *= 4.0
    return math.nan


def detect(seg: Segment, problem: OrbitProblem, options: ContinuationOptions, index: int) -> list[SpecialPoint]:
    """Every bifurcation between the two points of ``seg`` (one parameter free), located."""
    par = 2
    ta, tb = tests(seg.a, par), tests(seg.b, par)
    found: list[tuple[str, int]] = []
    # orientation sign of the tangent: sign(det(M - I) * t_par) (see the module notes)
    flips = (ta[0] * ta[4]) * (tb[0] * tb[4]) < 0.0
    if ta[0] * tb[0] < 0.0:
        found.append(("branch_point" if flips else "fold", 0))
    elif flips and ta[4] * tb[4] < 0.0:
        found.append(("branch_point", 4))  # crossed along a branch on which det(M - I) keeps its sign
    if ta[1] * tb[1] < 0.0:
        found.append(("period_doubling", 1))
    if ta[2] * tb[2] < 0.0 and (ta[3] < 0.0 or tb[3] < 0.0):
        found.append(("neimark_sacker", 2))
    out = []
    for kind, which in found:
        located = seg.locate(lambda p, w=which: tests(p, par)[w], options.bifurcation_tol)
        if located is None:
            continue
        pt, ea, eb = located
        tv = tests(pt, par)
        if kind == "neimark_sacker" and tv[3] >= 0.0:
            continue  # a neutral saddle: real multipliers with product 1
        sp = special_point(kind, problem, par, pt, index, (ea, eb), options, which, tv[which])
        if options.check != "none":
            fine = relocate(problem, which, pt, options)
            err = abs(fine - sp.value)
            sp = _replace(sp, step_error=err,
                          resolved=int(err / (1.0 / problem.scale[2]) <= options.resolution_tol) if math.isfinite(err)
                          else 0)
        out.append(sp)
    out.sort(key=lambda p: p.s)
    return out


def _replace(sp: SpecialPoint, **changes) -> SpecialPoint:
    from dataclasses import replace

    return replace(sp, **changes)


def switch_period_doubling(point: SpecialPoint, options=None) -> Seed:
    """A seed on the period-2p branch born at the period-doubling ``point``.

    At the period doubling the multiplier -1 has the eigenvector e; the period-2p branch
    leaves the point along e at fixed parameter (a pitchfork of the 2p-th iterate). The
    2p-th iterate is corrected on the hyperplane e . (S u - S u_pd) = h (h =
    ``options.switch_amplitude``, halved up to 20 times if needed), and accepted only if it
    is not the period-p orbit (|Phi^p(z) - z| > h/2, scaled) and its multiplier is still
    within 0.25 of +1 (near its birth). The seed carries the direction
    from the period-doubling point to itself, which orients the new branch's first step.
    Raises ``ValueError`` naming ``'point'`` for another kind or if switching fails.
    """
    options = ContinuationOptions.coerce(options)
    if not isinstance(point, SpecialPoint) or point.kind != "period_doubling":
        raise ValueError("'point': must be a period_doubling SpecialPoint of a branch")
    p = point.period
    params = dict(point.params)
    n = point.steps_per_period
    problem = OrbitProblem(params, (point.parameter,), p, n, options.escape_radius,
                           omega_ref=params["Omega"], scales=[options.parameter_scale])
    u_pd = np.array([point.x, point.v, point.value])
    ev = problem.evaluate(u_pd)
    if ev is None:
        raise ValueError("'point': its orbit escapes")
    w, vecs = np.linalg.eig(ev.M)
    e = np.real(vecs[:, int(np.argmin(np.abs(w + 1.0)))])
    S = problem.scale
    normal = np.r_[e * S[:2], 0.0]
    normal /= np.linalg.norm(normal)
    double = problem.with_period(2 * p)
    h = options.switch_amplitude
    for _ in range(_SWITCH_TRIES):
        anchor = S * u_pd + h * normal
        res = newton(double, anchor / S, A=normal[None, :], b=np.array([normal @ anchor]), tol=options.newton_tol,
                     max_iter=max(20, options.newton_max_iter), max_step=h)
        if res is not None:
            st = res.evaluation.strobe
            gap = np.max(np.abs((st[p] - st[0]) * S[:2]))
            mu = multipliers(res.evaluation.M)
            if gap > 0.5 * h and abs(mu[0] - 1.0) <= _SWITCH_NEAR_ONE:
                u = res.u
                seed_params = dict(params, **{point.parameter: float(u[2])})
                return Seed(params=seed_params, x=float(u[0]), v=float(u[1]), period=2 * p, multipliers=mu,
                            steps_per_period=n, source="period_doubling", parameter=point.parameter,
                            direction=u - u_pd)
        h *= 0.5
    raise ValueError(f"'point': no period-{2 * p} orbit found near the period doubling at "
                     f"{point.parameter} = {point.value}")
