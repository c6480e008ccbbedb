"""Where a branch starts: a periodic orbit Newton-corrected from a harmonic-balance
solution, from an explicit state, or from the settled stroboscopic samples of a simulation.

A :class:`Seed` is an orbit at fixed parameters, independent of the parameter a branch will
later follow; :func:`rayduff_kernels.continuation.continue_orbit` re-corrects it at the
branch's own steps per period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..harmonic_balance import _near, solve_point
from ..model import resolve_fields
from ..rhs import coefficient_rows
from .options import ContinuationOptions
from .shooting import OrbitProblem, full_params, newton, steps_for
from .spectrum import multipliers

__all__ = ["Seed", "seed_from_state", "seed_from_harmonic_balance", "seed_from_samples", "harmonic_balance_states"]

_MAX_PERIOD = 4096


@dataclass(frozen=True)
class Seed:
    """A periodic orbit to start a branch from.

    ``params``: every model parameter (public names); ``x``, ``v``: its state at t = 0
    (mod T); ``period``: in forcing periods; ``multipliers`` (2,) complex: the Floquet
    multipliers of its ``period``-th iterate at ``steps_per_period``; ``source``: how it was
    found. ``parameter`` and ``direction`` (dx, dv, dparameter; unscaled), set by branch
    switching, orient the first step of a branch in that parameter away from where it
    bifurcated.
    """

    params: dict[str, float]
    x: float
    v: float
    period: int
    multipliers: np.ndarray
    steps_per_period: int
    source: str
    parameter: str | None = None
    direction: np.ndarray | None = field(default=None, repr=False)

    @property
    def stable(self) -> bool:
        return bool(np.max(np.abs(self.multipliers)) < 1.0)


def _period(period) -> int:
    if isinstance(period, bool) or not isinstance(period, (int, np.integer)) or not 1 <= period <= _MAX_PERIOD:
        raise ValueError(f"'period': must be an integer in [1, {_MAX_PERIOD}], got {period!r}")
    return int(period)


def _number(name: str, value) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name!r}: must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name!r}: must be finite, got {value!r}")
    return out


def _correct(params: dict[str, float], x: float, v: float, period: int, options: ContinuationOptions,
             source: str, *, max_step: float = math.inf) -> Seed | None:
    n = steps_for(params["Omega"], options)
    problem = OrbitProblem(params, (), period, n, options.escape_radius)
    res = newton(problem, np.array([x, v]), tol=options.newton_tol, max_iter=max(40, options.newton_max_iter),
                 max_step=max_step)
    if res is None:
        return None
    return Seed(params=params, x=float(res.u[0]), v=float(res.u[1]), period=period,
                multipliers=multipliers(res.evaluation.M), steps_per_period=n, source=source)


def seed_from_state(params: Mapping, x: float, v: float, period: int = 1, options=None) -> Seed:
    """The period-``period`` orbit Newton-corrected from the state (x, v) at t = 0 (mod T).

    ``params``: model parameters by public name (scalars; missing ones take the defaults).
    Raises ``ValueError`` naming the field for bad input, and ``'x'`` when shooting from
    (x, v) does not converge to a periodic orbit.
    """
    options = ContinuationOptions.coerce(options)
    params = full_params(params)
    x, v, period = _number("x", x), _number("v", v), _period(period)
    seed = _correct(params, x, v, period, options, "state")
    if seed is None:
        raise ValueError(f"'x': shooting from (x, v) = ({x}, {v}) did not converge to a period-{period} orbit "
                         "(escaped, singular, or no convergence)")
    return seed


def seed_from_samples(params: Mapping, x_samples, v_samples, period: int, options=None, *,
                      tolerance: float = 1e-4) -> Seed:
    """The orbit through the last of a simulation's settled stroboscopic samples.

    ``x_samples``, ``v_samples``: 1-D, x(nT), v(nT) in time order (e.g. one point of
    :func:`rayduff_kernels.simulate`'s ``x``, ``v``); ``period``: its detected period (the
    simulation's ``period``). The samples must repeat with that period within ``tolerance``
    (relative to 1 + the attractor's size) over their last 2*period entries; the last sample
    is then Newton-corrected. Raises ``ValueError`` naming the field otherwise.
    """
    options = ContinuationOptions.coerce(options)
    params = full_params(params)
    period = _period(period)
    xs = np.asarray(x_samples, dtype=np.float64)
    vs = np.asarray(v_samples, dtype=np.float64)
    for name, arr in (("x_samples", xs), ("v_samples", vs)):
        if arr.ndim != 1:
            raise ValueError(f"{name!r}: must be one-dimensional, got shape {arr.shape}")
        if arr.size < 2 * period + 1:
            raise ValueError(f"{name!r}: needs at least 2*period + 1 = {2 * period + 1} samples, got {arr.size}")
        if not np.all(np.isfinite(arr[-(2 * period + 1):])):
            raise ValueError(f"{name!r}: the last samples are not finite (the orbit escaped)")
    if xs.size != vs.size:
        raise ValueError(f"'v_samples': must have the length of x_samples ({xs.size}), got {vs.size}")
    tail_x, tail_v = xs[-(2 * period + 1):], vs[-(2 * period + 1):]
    size = 1.0 + max(np.ptp(tail_x), np.ptp(tail_v) / params["Omega"])
    gap = max(np.max(np.abs(tail_x[period:] - tail_x[:-period])),
              np.max(np.abs(tail_v[period:] - tail_v[:-period])) / params["Omega"])
    if gap > tolerance * size:
        raise ValueError(f"'period': the samples do not repeat every {period} periods (gap {gap:.3g})")
    seed = _correct(params, float(xs[-1]), float(vs[-1]), period, options, "samples")
    if seed is None:
        raise ValueError(f"'x_samples': shooting from the last sample did not converge to a period-{period} orbit")
    return seed


def _hb_solutions(params: dict[str, float], amplitude_max: float | None):
    """(coefficient row, Omega, HB solutions (a, b, xi) smallest amplitude first) at ``params``."""
    _, table = resolve_fields(params)
    c = np.ascontiguousarray(coefficient_rows(table)[:, 0])
    return c, params["Omega"], solve_point(c, params["Omega"], amplitude_max)


def harmonic_balance_states(params: Mapping, *, amplitude_max: float | None = None) -> np.ndarray:
    """Every first-order harmonic-balance solution at ``params`` (scalars, public names), shape
    (k, 3): rows (a, b, xi), smallest amplitude A = hypot(a, b) first: the solutions
    :func:`seed_from_harmonic_balance` indexes (numpy only, no integration)."""
    sols = _hb_solutions(full_params(params), amplitude_max)[2]
    return np.array(sols, dtype=np.float64).reshape(len(sols), 3)


def seed_from_harmonic_balance(params: Mapping, solution: int = 0, options=None, *,
                               amplitude_max: float | None = None) -> Seed:
    """The true period-1 orbit near a first-order harmonic-balance solution.

    ``solution``: index into the HB solutions at ``params`` sorted by amplitude ascending
    (the order of :func:`rayduff_kernels.harmonic_balance`'s branches). The HB state
    x(0) = xi + a, v(0) = Omega*b starts Newton (steps limited to 0.5*A + 0.1, as in
    harmonic balance's own stability shooting); the orbit found must have the HB solution's
    first-harmonic content within 0.3*A + 0.05. Raises ``ValueError`` naming ``'solution'``
    when there is no such solution or no true orbit near it.
    """
    options = ContinuationOptions.coerce(options)
    params = full_params(params)
    if isinstance(solution, bool) or not isinstance(solution, (int, np.integer)) or solution < 0:
        raise ValueError(f"'solution': must be an integer >= 0, got {solution!r}")
    c, W, sols = _hb_solutions(params, amplitude_max)
    if solution >= len(sols):
        raise ValueError(f"'solution': there are {len(sols)} harmonic-balance solutions here, got index {solution}")
    a, b, xi = sols[solution]
    A = math.hypot(a, b)
    seed = _correct(params, xi + a, W * b, 1, options, "harmonic_balance", max_step=0.5 * A + 0.1)
    if seed is None or not _near(c, W, np.array([seed.x, seed.v]), seed.steps_per_period,
                                 np.array([a, b, xi])):
        raise ValueError(f"'solution': no true periodic orbit near harmonic-balance solution {solution} "
                         f"(A = {A:.4g}, xi = {xi:.4g})")
    return seed

