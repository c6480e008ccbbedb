"""`simulate`: exponents, stroboscopic samples, regimes and the resolution check for any grid.

Shapes: ``params`` broadcast to ``shape``; every output has leading dims ``shape``.
Units: times in the model's dimensionless time, exponents per unit time.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from .adaptive_runner import integrate_adaptive
from .classify import compare_runs, label, period_of
from .fixed_runner import integrate_groups
from .model import resolve_fields
from .options import ScanOptions
from .rhs import ROW, coefficient_rows
from .types import Outcome
from .validation import InputError, Option

__all__ = ["simulate", "steps_per_period", "as_options", "check_selection", "half_step", "resolution_agreement",
           "CHECK_KEYS", "tail_length"]


#: The tangent vectors :func:`simulate` integrates: 0 none, 1 the largest exponent, 2 both.
TANGENTS = Option("tangents", "integer", 2, "tangent vectors integrated (0, 1 or 2)", minimum=0, maximum=2)


def as_options(options: ScanOptions | Mapping | None) -> ScanOptions:
    """A :class:`ScanOptions` from an instance, a mapping of option names, or ``None`` (defaults)."""
    return ScanOptions.coerce(options)


def steps_per_period(Omega: np.ndarray, options: ScanOptions, multiple: int = 1) -> np.ndarray:
    """RK4 steps per forcing period: n = max(min_steps_per_period, ceil(T/max_step)) rounded up
    to the ladder 4, 5, 6, 7 times a power of two (at most 25 % more steps, about 10 % on
    average), then to a multiple of ``multiple``. A function of each point's own Omega only, so
    a trajectory's step never depends on the other points of its batch.

    DESIGN CHOICE: trajectories run in lockstep only with trajectories of the same step count;
    without the ladder every Omega of a frequency scan would have its own count, and its lane
    blocks would be mostly padding."""
    T = 2.0 * np.pi / np.asarray(Omega, dtype=np.float64)
    n = np.maximum(options.min_steps_per_period, np.ceil(T / options.max_step - 1e-9)).astype(np.int64)
    e = np.maximum(np.floor(np.log2(n)).astype(np.int64) - 2, 0)
    N = -(-n // (1 << e)) * (1 << e)
    if multiple > 1:
        N = -(-N // multiple) * multiple
    return N


def tail_length(opts: ScanOptions) -> int:
    """Strobe points kept per trajectory to identify its attractor: ``attractor_points``, at
    least ``max_period`` (a cycle's points come from them)."""
    return max(opts.attractor_points, opts.max_period)


def _run(table: np.ndarray, opts: ScanOptions, tangents: int, factor: int, targets=None) -> dict[str, np.ndarray]:
    Omega = table[ROW["Omega"]]
    T = 2.0 * np.pi / Omega
    N = steps_per_period(Omega, opts) * factor
    if factor > 1 and opts.step_control == "step":
        # the resolution check halves every step, refined sub-steps included: the step test
        # accepts a sub-step whose own h*rate is at most `accuracy`, so the same excursion is
        # split twice as finely only with `accuracy` divided by the same factor (control
        # `period` keeps its earlier check: the coarse step halved, the bound unchanged)
        opts = opts.replace(accuracy=opts.accuracy / factor)
    K = tail_length(opts)
    args = (coefficient_rows(table), T, table[ROW["x0"]].copy(), table[ROW["v0"]].copy(), N)
    if opts.duration == "adaptive":
        raw = integrate_adaptive(*args, tangents=tangents, options=opts, tail=K, targets=targets)
    else:  # fixed windows have no early stop: every trajectory runs them in full
        raw = _run_fixed(args, opts, tangents, K)
        raw["stopped"] = np.zeros(table.shape[1], dtype=np.int64)
    raw["cycle"] = _cycles(raw, opts.max_period, opts.periodic_tol)
    raw["regime"] = label(raw["outcome"], raw["lle"], raw["lle_stderr"], raw["lle2"],
                          chaos_threshold=opts.chaos_threshold, tangents=tangents)
    raw["steps_per_period"] = N.astype(np.int32)
    raw["T"] = T
    return raw


def _cycles(raw: dict, max_period: int, periodic_tol: float) -> np.ndarray:
    """(n, max_period, 2): a periodic orbit's p cycle points in time order (the last at the
    window's last strobe time), NaN beyond p and for the others. The adaptive kernel's Newton-corrected points where it computed them (periodic
    windows with tangent vectors), otherwise the tail's last p strobe points."""
    n, K, _ = raw["tail"].shape
    cyc = raw.get("cycle")
    cyc = np.full((n, max_period, 2), np.nan) if cyc is None else cyc.copy()
    per = np.where(raw["outcome"] == Outcome.PERIODIC, raw["period"], 0).astype(np.int64)
    cyc[per == 0] = np.nan
    for p in np.unique(per[per > 0]):
        rows = np.flatnonzero((per == p) & np.isnan(cyc[:, 0, 0]))
        cyc[rows, :p] = raw["tail"][rows, K - p:]
    # the smallest divisor with which the cycle's points repeat (a period-1 orbit approached
    # through a multiplier near -1 settles as period 2 first)
    for p in np.unique(per[per > 1]):
        p = int(p)
        rows = np.flatnonzero(per == p)
        pts = cyc[rows, :p]
        tol = periodic_tol * (1.0 + np.nanmax(np.abs(pts), axis=(1, 2)))
        for d in range(1, p):
            if p % d:
                continue
            hit = np.abs(pts - np.roll(pts, -d, axis=1)).max(axis=(1, 2)) <= tol
            hit &= raw["period"][rows] == p
            raw["period"][rows[hit]] = d
            cyc[rows[hit], d:] = np.nan
    return cyc


def _run_fixed(args, opts: ScanOptions, tangents: int, K: int) -> dict[str, np.ndarray]:
    """Today's fixed windows: every trajectory runs transient_periods + periods periods; the
    recurrence test reads the last max(samples, K) samples of the window (at most periods)."""
    n_rec = min(opts.periods, max(opts.samples, K))
    raw = integrate_groups(
        *args,
        tangents=tangents,
        transient_periods=opts.transient_periods,
        warmup_periods=opts.warmup_periods if tangents else 0,
        periods=opts.periods,
        samples=n_rec,
        renorm_periods=opts.renorm_periods,
        lle_blocks=opts.lle_blocks,
        accuracy=opts.accuracy,
        max_refinement=opts.max_refinement,
        escape_radius=opts.escape_radius,
        step_control=opts.step_control,
    )
    T = args[1]
    escaped = np.isfinite(raw["escape_time"])
    xs, vs = raw["x"], raw["v"]
    period = period_of(xs, vs, max_period=opts.max_period, periodic_tol=opts.periodic_tol)
    period[escaped] = 0
    outcome = np.full(T.shape, int(Outcome.APERIODIC), dtype=np.int8)
    outcome[period > 0] = Outcome.PERIODIC
    outcome[escaped] = Outcome.ESCAPED
    tail = np.full((T.shape[0], K, 2), np.nan)
    k = min(K, n_rec)
    tail[:, K - k:, 0] = xs[:, n_rec - k:]
    tail[:, K - k:, 1] = vs[:, n_rec - k:]
    raw["x"] = np.ascontiguousarray(xs[:, n_rec - opts.samples:])
    raw["v"] = np.ascontiguousarray(vs[:, n_rec - opts.samples:])
    raw["tail"] = tail
    raw["outcome"], raw["period"] = outcome, period
    raw["lle_stderr"] = _block_stderr(raw["blocks"], T, opts) if tangents else np.full(T.shape, np.nan)
    raw["lle_stderr"][escaped] = np.nan
    n = T.shape[0]
    raw["transient_periods"] = np.full(n, opts.transient_periods, dtype=np.int32)
    raw["window_periods"] = np.where(escaped, 0, opts.periods).astype(np.int32)
    total = opts.transient_periods + opts.periods
    with np.errstate(invalid="ignore"):
        esc_period = np.floor(raw["escape_time"] / T) + 1
    raw["periods_run"] = np.where(escaped, np.nan_to_num(esc_period), total).astype(np.int64)
    return raw


def _block_stderr(blocks: np.ndarray, T: np.ndarray, opts: ScanOptions) -> np.ndarray:
    """Standard error of the largest exponent from the means over ``lle_blocks`` blocks."""
    nb = opts.lle_blocks
    counts = np.bincount((np.arange(opts.periods) * nb) // opts.periods, minlength=nb)
    used = counts > 0
    if used.sum() < 2:
        return np.full(T.shape, np.nan)
    rates = blocks[:, used] / (counts[used][None, :] * T[:, None])
    return rates.std(axis=1, ddof=1) / math.sqrt(used.sum())


def _check_selection(table: np.ndarray, opts: ScanOptions) -> np.ndarray:
    """Points that the half-step check recomputes: all, none, or a pseudo-random sample drawn
    from each point's own inputs (a hash of its field values), so the sample does not depend on
    how the grid was chunked."""
    n = table.shape[1]
    if opts.check == "none" or n == 0:
        return np.zeros(n, dtype=bool)
    if opts.check == "all":
        return np.ones(n, dtype=bool)
    bits = np.ascontiguousarray(table.T).view(np.uint64)
    h = np.full(n, 0x9E3779B97F4A7C15, dtype=np.uint64)
    with np.errstate(over="ignore"):
        for col in bits.T:
            h ^= col
            h *= np.uint64(0xBF58476D1CE4E5B9)
            h ^= h >> np.uint64(31)
        h *= np.uint64(0x94D049BB133111EB)
        h ^= h >> np.uint64(29)
    u = (h >> np.uint64(11)).astype(np.float64) / float(1 << 53)
    return u < opts.check_fraction


#: The outputs of :func:`simulate` the half-step comparison reads (and :func:`half_step` returns).
CHECK_KEYS = ("regime", "period", "escape_time", "lle", "x", "v", "tail")


def _half_step_table(table: np.ndarray, opts: ScanOptions, tangents: int) -> dict[str, np.ndarray]:
    fine = _run(table, opts, tangents, factor=2)
    out = {k: fine[k] for k in CHECK_KEYS}
    out["step"] = fine["T"] / fine["steps_per_period"]
    return out


def _agreement(coarse: Mapping[str, np.ndarray], fine: Mapping[str, np.ndarray], opts: ScanOptions) -> np.ndarray:
    ok = compare_runs(coarse, fine, 2.0 * fine["step"], lle_tol=opts.check_lle_tol, sample_tol=opts.check_sample_tol,
                      escape_tol=opts.check_escape_tol, same_times=opts.duration == "fixed")
    return ok.astype(np.int8)


def check_selection(params: Mapping[str, object] | None = None, options: ScanOptions | Mapping | None = None) -> np.ndarray:
    """Which points of the grid ``params`` the half-step check recomputes under ``options``
    (bool, shape of the broadcast grid): all, none, or a sample drawn from each point's own
    inputs, so a point is chosen whichever grid or batch it comes in."""
    opts = as_options(options)
    shape, table = resolve_fields(params)
    return _check_selection(table, opts).reshape(shape)


def half_step(params: Mapping[str, object] | None = None, options: ScanOptions | Mapping | None = None, *,
              tangents: int = 2) -> dict[str, np.ndarray]:
    """The points of ``params`` integrated at half the step :func:`simulate` takes: the
    :data:`CHECK_KEYS` outputs and
    ``step`` (the half step, time units), each with leading dims the grid's shape.

    With :func:`resolution_agreement` this is :func:`simulate`'s resolution check in two
    parts, so a scan cut into blocks can run the recomputations of all its blocks together
    (whole lockstep blocks) instead of a few padded ones per block."""
    tangents = TANGENTS.check(tangents)
    opts = as_options(options)
    shape, table = resolve_fields(params)
    fine = _half_step_table(table, opts, tangents)
    return {k: a.reshape(shape + a.shape[1:]) for k, a in fine.items()}


def resolution_agreement(coarse: Mapping[str, np.ndarray], fine: Mapping[str, np.ndarray],
                         options: ScanOptions | Mapping | None = None) -> np.ndarray:
    """Per point (int8, the points' shape): 1 if :func:`simulate`'s outcome ``coarse`` (its
    :data:`CHECK_KEYS`) agrees with :func:`half_step`'s ``fine`` within the options' check
    tolerances, else 0. ``simulate`` stores this as ``resolved`` for the points it checks
    (and 0 wherever the accuracy bound could not be met)."""
    opts = as_options(options)
    shape = np.shape(fine["step"])
    n = int(np.prod(shape, dtype=np.int64))

    def flat(d, k):
        a = np.asarray(d[k])
        return a.reshape((n,) + a.shape[len(shape):])

    c = {k: flat(coarse, k) for k in CHECK_KEYS}
    f = {k: flat(fine, k) for k in (*CHECK_KEYS, "step")}
    return _agreement(c, f, opts).reshape(shape)


_PUBLIC = ("x", "v", "lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time",
           "resolved", "steps_per_period", "refinement", "outcome", "transient_periods", "window_periods",
           "periods_run", "tail", "cycle")


def simulate(params: Mapping[str, object] | None = None, options: ScanOptions | Mapping | None = None, *,
             tangents: int = 2) -> dict[str, np.ndarray]:
    """Integrate every point of a parameter grid and characterise its long-time behaviour.

    ``params`` maps public names (``eps, mu, beta, k1, k2, gamma, alpha, lambda, F, Omega, x0,
    v0``) to scalars or arrays that broadcast to ``shape``; ``options`` a :class:`ScanOptions`
    or mapping; ``tangents`` the number of tangent vectors (0: none, 1: largest exponent,
    2: both exponents and the divergence check).

    Duration (``options.duration``): ``adaptive`` (default) runs each trajectory until it has
    settled and its exponents have converged (:mod:`rayduff_kernels.settle`); ``fixed`` runs
    ``transient_periods`` + ``periods`` periods. Either way a point's result depends on its own
    inputs only, bit for bit (not on its batch, its neighbours or their order).

    Returns arrays with leading dims ``shape``:

    * ``x``, ``v`` — (shape + (samples,)) stroboscopic samples x(nT), v(nT), the last
      ``samples`` of the averaging window, oldest first (NaN once escaped);
    * ``tail`` — (shape + (K, 2)) the last K = max(attractor_points, max_period) strobe points
      (x, v) of the window, oldest first (NaN where the window was shorter): what
      :mod:`rayduff_kernels.attractors` identifies an aperiodic attractor from;
    * ``cycle`` — (shape + (max_period, 2)) a periodic orbit's p cycle points in time order
      (NaN beyond p and for other orbits): with adaptive duration and tangent vectors, the
      window's last cycle corrected by a Newton step of the period map (its monodromy from the
      tangent vectors), else the last p strobe points;
    * ``lle``, ``lle2`` — largest and second Lyapunov exponents (1/time; NaN if escaped or
      not computed; for a periodic orbit with adaptive duration its Floquet exponents);
      ``lle_stderr`` — standard error of ``lle`` from block means; ``div_mean`` — time average
      of the divergence da/dv (equals lle + lle2);
    * ``regime`` (int8, :class:`Regime`, rules in :mod:`rayduff_kernels.classify`),
      ``outcome`` (int8, :class:`Outcome`: how the run ended), ``period`` (int16, forcing
      periods; 0 unless periodic), ``escape_time`` (time of leaving the escape radius; NaN if
      bounded);
    * ``transient_periods``, ``window_periods`` (int32): where the averaging window started and
      its length, in forcing periods; ``periods_run`` (int64): every period integrated;
    * ``resolved`` (int8): 1 the outcome agrees at half the step, 0 it does not (or the
      accuracy bound could not be met within ``max_refinement``), -1 not checked;
    * ``steps_per_period`` (int32), ``refinement`` (int32: largest step refinement used).
    """
    tangents = TANGENTS.check(tangents)
    opts = as_options(options)
    shape, table = resolve_fields(params)
    raw = _run(table, opts, tangents, factor=1)
    resolved = np.full(table.shape[1], -1, dtype=np.int8)
    sel = _check_selection(table, opts)
    if sel.any():
        fine = _half_step_table(np.ascontiguousarray(table[:, sel]), opts, tangents)
        coarse = {k: raw[k][sel] for k in CHECK_KEYS}
        resolved[sel] = _agreement(coarse, fine, opts)
    resolved[raw["limited"]] = 0
    raw["resolved"] = resolved
    out = {}
    for key in _PUBLIC:
        arr = raw[key]
        out[key] = arr.reshape(shape + arr.shape[1:])
    return out

