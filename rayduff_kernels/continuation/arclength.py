"""Pseudo-arclength continuation of a one-dimensional solution set, with step-size control
and the location of zeros of test functions between two points (bracketing secant).

The solution set is that of a shooting problem (:class:`.shooting.OrbitProblem`, d unknowns)
with optional extra equations, d - 1 equations in all, so it is a curve. Everything here
works in scaled coordinates (S u). A step from a point P with unit tangent t and length ds
predicts S u_P + ds*t and corrects on the hyperplane through that prediction normal to t,
so the curve is followed through folds of any parameter.

DESIGN CHOICE (step control): the step grows by 1.3 after a point accepted in <= 3
evaluations with a tangent turn below half of ``max_angle`` and the multipliers' test
functions moved by less than half of ``max_test_change``; it shrinks by 0.6 after >= 5,
and a step that fails (no convergence, escape), turns the tangent by more than
``max_angle`` or moves the test functions by more than ``max_test_change`` is retried at
half the size, down to ``ds_min``. The last rule keeps bifurcations from being stepped over
in pairs (in a period-doubling cascade a whole branch is a tiny fraction of a unit step:
without it a first step of 0.01 jumped from the period-16 orbit to a distant one). Each
Newton correction is limited to the step length itself, so a corrector cannot jump to a
distant branch, and Newton starts from the second-order prediction (the curvature from the
last two tangents; see :func:`follow`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .shooting import Extra, NewtonResult, OrbitProblem, newton

__all__ = ["Curve", "Point", "follow", "Segment"]


@dataclass
class Point:
    """A corrected point: ``u`` unscaled, ``su`` scaled, ``tau`` unit tangent (scaled),
    ``result`` its Newton result (the accepted evaluation), ``s`` arclength from the start."""

    u: np.ndarray
    su: np.ndarray
    tau: np.ndarray
    result: NewtonResult
    s: float
    cache: dict = field(default_factory=dict)


class Curve:
    """The solution curve of ``problem`` (2 equations) plus ``extra`` (d - 3 equations)."""

    def __init__(self, problem: OrbitProblem, options, extra: Extra | None = None, extra_tol: float = 0.0):
        self.problem = problem
        self.options = options
        self.extra = extra
        self.extra_tol = extra_tol
        self.S = problem.scale
        self.d = problem.scale.size

    def jacobian(self, res: NewtonResult) -> np.ndarray:
        """The scaled Jacobian (d - 1, d) of the equations at an accepted point."""
        ev = res.evaluation
        J = ev.jac * self.S[:2, None] / self.S[None, :]
        if self.extra is not None:
            _, grad = self.extra(res.u, ev)
            J = np.vstack([J, grad / self.S[None, :]])
        return J

    def tangent(self, res: NewtonResult, previous: np.ndarray | None) -> np.ndarray | None:
        """Unit tangent at an accepted point, oriented along ``previous`` (bordered solve),
        or any unit null vector if ``previous`` is None (SVD)."""
        J = self.jacobian(res)
        if previous is None:
            _, _, vt = np.linalg.svd(J)
            t = vt[-1]
        else:
            try:
                t = np.linalg.solve(np.vstack([J, previous]), np.r_[np.zeros(self.d - 1), 1.0])
            except np.linalg.LinAlgError:
                return None
        norm = np.linalg.norm(t)
        if not np.isfinite(norm) or norm == 0.0:
            return None
        return t / norm

    def correct(self, guess: np.ndarray, normal: np.ndarray, anchor: np.ndarray, max_step: float) -> NewtonResult | None:
        """Newton from ``guess`` (unscaled) on the equations and normal . (S u - anchor) = 0."""
        o = self.options
        return newton(self.problem, guess, A=normal[None, :], b=np.array([normal @ anchor]), extra=self.extra,
                      extra_tol=self.extra_tol, tol=o.newton_tol, max_iter=o.newton_max_iter, max_step=max_step)

    def point(self, res: NewtonResult, previous: np.ndarray | None, s: float) -> Point | None:
        tau = self.tangent(res, previous)
        if tau is None:
            return None
        return Point(u=res.u, su=self.S * res.u, tau=tau, result=res, s=s)


@dataclass
class Segment:
    """Two neighbouring points and the step between them: b lies on the hyperplane through
    a.su + ds*a.tau normal to a.tau. :meth:`locate` finds zeros of a function of the points."""

    curve: Curve
    a: Point
    b: Point
    ds: float

    def at(self, sigma: float) -> Point | None:
        """The curve's point on the hyperplane through a.su + sigma*a.tau normal to a.tau."""
        if sigma == 0.0:
            return self.a
        if sigma == self.ds:
            return self.b
        w = sigma / self.ds
        guess = (1.0 - w) * self.a.u + w * self.b.u
        res = self.curve.correct(guess, self.a.tau, self.a.su + sigma * self.a.tau, max_step=self.ds)
        if res is None:
            return None
        pt = self.curve.point(res, self.a.tau, 0.0)
        if pt is not None:
            pt.s = self.a.s + float(np.linalg.norm(pt.su - self.a.su))
        return pt

    def locate(self, fn: Callable[[Point], float], tol: float) -> tuple[Point, Point, Point] | None:
        """A zero of ``fn`` between a and b (where it changes sign), bracketed in sigma to
        within ``tol`` by the Illinois variant of regula falsi, with bisection whenever a
        step fails to halve the bracket. Returns (best point, bracket end a, bracket end b)
        or None if a corrector failed twice."""
        pa, pb = self.a, self.b
        fa, fb = fn(pa), fn(pb)
        lo, hi = 0.0, self.ds
        if fa == 0.0:
            return pa, pa, pa
        if fb == 0.0:
            return pb, pb, pb
        side = 0
        width = hi - lo
        for it in range(200):
            if hi - lo <= tol:
                break
            c = hi - fb * (hi - lo) / (fb - fa)
            # DESIGN CHOICE: every third try, or when the secant leaves the bracket, bisect
            if not (lo < c < hi) or it % 3 == 2 and (hi - lo) > 0.5 * width:
                c = 0.5 * (lo + hi)
            if it % 3 == 2:
                width = hi - lo
            pc = self.at(c)
            if pc is None:
                c = 0.5 * (lo + hi)
                pc = self.at(c)
                if pc is None:
                    return None
            fc = fn(pc)
            if fc == 0.0:
                return pc, pc, pc
            if (fc > 0) == (fb > 0):
                hi, fb, pb = c, fc, pc
                if side == 1:
                    fa *= 0.5
                side = 1
            else:
                lo, fa, pa = c, fc, pc
                if side == -1:
                    fb *= 0.5
                side = -1
        best = pa if abs(fn(pa)) <= abs(fn(pb)) else pb
        return best, pa, pb


OnSegment = Callable[[Segment], bool]


def follow(curve: Curve, start: Point, *, bounds: Sequence[tuple[int, float, float]], on_segment: OnSegment,
           on_bound: Callable[[Segment, int, float], Point | None], max_points: int,
           change: Callable[[Point, Point], float] | None = None, ds: float | None = None) -> tuple[list[Point], str]:
    """Follow the curve from ``start`` along ``start.tau``, first step ``ds`` (default
    ``options.ds``).

    ``bounds``: (index into u, lo, hi): the run stops where u leaves [lo, hi], at the point
    ``on_bound(segment, index, bound)`` returns (located on the bound). ``on_segment`` is
    called for every accepted step (detection); it returns True to stop after it.
    ``change(a, b)``: a measure of how much the multipliers moved in a step; a step with
    change > ``options.max_test_change`` is retried at half the size, like one that turns
    too much. Returns the points and the stop reason (see :class:`.results.Branch`).
    """
    o = curve.options
    points = [start]
    ds = min(max(o.ds if ds is None else ds, o.ds_min), o.ds_max)
    cos_max = math.cos(o.max_angle)
    while True:
        if len(points) >= max_points:
            return points, "max_points"
        a = points[-1]
        anchor = a.su + ds * a.tau
        guess = anchor
        if len(points) > 1:
            # DESIGN CHOICE: Newton starts from the second-order prediction (the curvature from
            # the last two tangents), O(ds^3) off the curve instead of O(ds^2): one evaluation
            # fewer per point at the default tolerance (benchmarks/continuation.py: 3.3 -> 2.x)
            prev = points[-2]
            h = a.s - prev.s
            if h > 0.0:
                guess = anchor + 0.5 * ds * ds * (a.tau - prev.tau) / h
        res = curve.correct(guess / curve.S, a.tau, anchor, max_step=ds)
        b = curve.point(res, a.tau, 0.0) if res is not None else None
        turn = float(b.tau @ a.tau) if b is not None else -1.0
        moved = change(a, b) if (change is not None and b is not None) else 0.0
        if b is None or ((turn < cos_max or moved > o.max_test_change) and ds > o.ds_min):
            if ds <= o.ds_min:
                escaped = curve.problem.evaluate(a.u + ds * a.tau / curve.S) is None
                return points, "escaped" if escaped else "step_too_small"
            ds = max(0.5 * ds, o.ds_min)
            continue
        b.s = a.s + float(np.linalg.norm(b.su - a.su))
        seg = Segment(curve, a, b, ds)
        for index, lo, hi in bounds:
            if not lo <= b.u[index] <= hi:
                bound = hi if b.u[index] > hi else lo
                end = on_bound(seg, index, bound)
                if end is not None:
                    # detection up to the end point only
                    on_segment(Segment(curve, a, end, float(a.tau @ (end.su - a.su))))
                    points.append(end)
                return points, "bound"
        stop = on_segment(seg)
        points.append(b)
        if stop:
            return points, "bifurcation"
        if len(points) > 5 and np.linalg.norm(b.su - start.su) < ds and float(b.tau @ start.tau) > 0.9:
            return points, "closed_loop"
        if res.iterations <= 3 and turn > math.cos(0.5 * o.max_angle) and moved <= 0.5 * o.max_test_change:
            ds = min(1.3 * ds, o.ds_max)
        elif res.iterations >= 5:
            ds = max(0.6 * ds, o.ds_min)
