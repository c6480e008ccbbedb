"""Regime labels from a run's outcome and its exponents, periods of stroboscopic series, and the
half-step comparison.

Labels (:func:`label`; thresholds are options of :class:`rayduff_kernels.options.ScanOptions`).
Every trajectory gets exactly one; "SE" is ``lle_stderr``, the standard error of the largest
exponent lle, and "significantly" means by more than 3 SE:

* escaped when it left the escape radius;
* periodic with period p when the recurrence test settled it (adaptive duration,
  :mod:`rayduff_kernels.settle`) or, with fixed windows, when its last max(samples,
  attractor_points) samples repeat p periods later (smallest p <= ``max_period``):
  |x[n+p] - x[n]| and |v[n+p] - v[n]| <= ``periodic_tol`` * (1 + attractor size), the size
  being the largest |x| or |v| among them; unless its lle is significantly positive: a cycle
  that repels is not an attractor (the orbit sits near a saddle cycle it will leave), so it is
  unsettled;
* unsettled when the transient budget ran out (adaptive duration);
* otherwise (bounded, settled, not periodic):
  - chaotic: lle > ``chaos_threshold`` and lle - 3 SE > 0;
  - weakly chaotic: lle - 3 SE > 0 but lle <= ``chaos_threshold``;
  - quasi-periodic: |lle| <= 3 SE and the second exponent lle2 < 0 (not checked when only one
    tangent vector was integrated);
  - unsettled: lle + 3 SE < 0 (a contracting orbit is converging to a periodic attractor it
    has not reached, or to one of period > ``max_period``: never a torus), |lle| <= 3 SE with
    lle2 >= 0 (no transverse attraction), SE unknown (a window of fewer than two blocks), or
    no exponent computed (``tangents`` = 0).
"""

from __future__ import annotations

import numpy as np

from .types import Outcome, Regime

__all__ = ["classify", "label", "period_of", "canonical_cycle", "compare_runs"]

#: How many standard errors make an exponent significantly non-zero.
SIGNIFICANCE = 3.0


def _scale(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        size = np.fmax(np.nanmax(np.abs(x), axis=-1, initial=0.0), np.nanmax(np.abs(v), axis=-1, initial=0.0))
    return 1.0 + size


def period_of(x: np.ndarray, v: np.ndarray, *, max_period: int, periodic_tol: float) -> np.ndarray:
    """Smallest p <= ``max_period`` with which the samples ``x``, ``v`` (n, s) repeat within
    ``periodic_tol`` * (1 + attractor size), or 0 (int16, shape (n,)); NaN samples never repeat."""
    n, s = x.shape
    period = np.zeros(n, dtype=np.int16)
    tol = periodic_tol * _scale(x, v)
    undecided = np.ones(n, dtype=bool)
    with np.errstate(invalid="ignore"):
        for p in range(1, min(max_period, s - 1) + 1):
            # the last pair first: only rows it lets through get the full test (same result;
            # the full test over every row cost 20 % of a short fixed-window scan)
            cand = undecided & (np.abs(x[:, -1] - x[:, -1 - p]) <= tol) & (np.abs(v[:, -1] - v[:, -1 - p]) <= tol)
            if not cand.any():
                continue
            idx = np.flatnonzero(cand)
            dx = np.abs(x[idx, p:] - x[idx, :-p]).max(axis=1)
            dv = np.abs(v[idx, p:] - v[idx, :-p]).max(axis=1)
            hit = idx[(dx <= tol[idx]) & (dv <= tol[idx])]
            period[hit] = p
            undecided[hit] = False
    return period


def label(outcome: np.ndarray, lle: np.ndarray, lle_stderr: np.ndarray, lle2: np.ndarray, *,
          chaos_threshold: float, tangents: int) -> np.ndarray:
    """Regime codes (int8, :class:`Regime`) from outcomes (:class:`Outcome`) and exponents, by
    the rules of the module docstring. All arrays have one shape."""
    outcome = np.asarray(outcome)
    regime = np.full(outcome.shape, int(Regime.UNSETTLED), dtype=np.int8)
    regime[outcome == Outcome.ESCAPED] = Regime.ESCAPED
    regime[outcome == Outcome.PERIODIC] = Regime.PERIODIC
    aper = outcome == Outcome.APERIODIC
    if tangents == 0:
        return regime
    with np.errstate(invalid="ignore"):
        band = SIGNIFICANCE * lle_stderr
        known = np.isfinite(lle) & np.isfinite(band)
        above = known & (lle - band > 0)
        # measured: 1 of the 10000 points of the Fig. 15 basin (benchmarks/settle.py) repeated with
        # period 2 and Floquet exponent +0.025
        regime[(outcome == Outcome.PERIODIC) & above] = Regime.UNSETTLED
        below = known & (lle + band < 0)
        zero = known & ~above & ~below
        transverse = (lle2 < 0) if tangents >= 2 else np.ones(outcome.shape, dtype=bool)
        regime[aper & above & (lle > chaos_threshold)] = Regime.CHAOTIC
        regime[aper & above & ~(lle > chaos_threshold)] = Regime.WEAKLY_CHAOTIC
        regime[aper & zero & transverse] = Regime.QUASIPERIODIC
    return regime


def classify(x: np.ndarray, v: np.ndarray, lle: np.ndarray, escaped: np.ndarray, *, max_period: int,
             periodic_tol: float, chaos_threshold: float, lle_stderr: np.ndarray | None = None,
             lle2: np.ndarray | None = None, tangents: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Regime codes (int8) and periods (int16) of fixed-window runs: samples ``x``, ``v`` of shape
    (n, samples), exponents (n,), ``escaped`` (n,) bool. Without ``lle_stderr`` the exponent's
    error is taken as 0."""
    n = x.shape[0]
    period = period_of(x, v, max_period=max_period, periodic_tol=periodic_tol)
    period[escaped] = 0
    outcome = np.full(n, int(Outcome.APERIODIC), dtype=np.int8)
    outcome[period > 0] = Outcome.PERIODIC
    outcome[escaped] = Outcome.ESCAPED
    se = np.zeros(n) if lle_stderr is None else lle_stderr
    l2 = np.full(n, -np.inf) if lle2 is None else lle2
    return label(outcome, lle, se, l2, chaos_threshold=chaos_threshold, tangents=tangents), period


def canonical_cycle(tail: np.ndarray, period: np.ndarray) -> np.ndarray:
    """The cycle of each periodic trajectory, independent of the phase it was sampled at.

    ``tail`` (n, K, 2): the last K strobe points (x, v), oldest first; ``period`` (n,) (0: not
    periodic). Returns (n, K, 2): the last p points rotated so that the lexicographically
    smallest (x, then v) comes first, NaN beyond p and for non-periodic rows."""
    n, K, _ = tail.shape
    out = np.full(tail.shape, np.nan)
    for p in np.unique(period):
        p = int(p)
        if p <= 0 or p > K:
            continue
        rows = np.flatnonzero(period == p)
        pts = tail[rows, K - p:, :]
        order = np.lexsort((pts[:, :, 1], pts[:, :, 0]), axis=-1)
        first = order[:, 0]
        cols = (first[:, None] + np.arange(p)[None, :]) % p
        out[rows, :p, :] = np.take_along_axis(pts, cols[:, :, None], axis=1)
    return out


def _cycle_distance(a_tail: np.ndarray, b_tail: np.ndarray, period: np.ndarray) -> np.ndarray:
    """Hausdorff distance (max norm) between the last p points of two tails, per row (inf where
    p is 0 or exceeds the tail): phase-independent."""
    n, K, _ = a_tail.shape
    d = np.full(n, np.inf)
    for p in np.unique(period):
        p = int(p)
        if p <= 0 or p > K:
            continue
        rows = np.flatnonzero(period == p)
        a = a_tail[rows, K - p:, None, :]
        b = b_tail[rows, None, K - p:, :]
        pair = np.abs(a - b).max(axis=-1)  # (rows, p, p)
        d[rows] = np.fmax(pair.min(axis=2).max(axis=1), pair.min(axis=1).max(axis=1))
    return d


def compare_runs(coarse: dict, fine: dict, h: np.ndarray, *, lle_tol: float, sample_tol: float,
                 escape_tol: float, same_times: bool = True) -> np.ndarray:
    """Whether each point's outcome at step h (``coarse``) agrees with step h/2 (``fine``).

    Agreement: the same regime (and period); escape times within ``escape_tol`` of the escape
    time (and at least the fine step ``h``/2); largest exponents within ``lle_tol``; for
    non-chaotic bounded orbits sampled at the same times (``same_times``: fixed windows) the
    last samples within ``sample_tol`` * (1 + attractor size) (chaotic samples diverge by
    nature and are compared through the exponent only). With adaptive duration the runs end at
    different times: periodic orbits compare their cycles as point sets (phase-independent,
    from ``tail``), aperiodic ones through the exponent only. Returns a bool array.
    """
    same = (coarse["regime"] == fine["regime"]) & (coarse["period"] == fine["period"])
    esc = coarse["regime"] == int(Regime.ESCAPED)
    with np.errstate(invalid="ignore"):
        te_ok = np.abs(coarse["escape_time"] - fine["escape_time"]) <= np.maximum(escape_tol * fine["escape_time"], 0.5 * h)
        l1, l2 = coarse["lle"], fine["lle"]
        lle_ok = np.where(np.isfinite(l1) & np.isfinite(l2), np.abs(l1 - l2) <= lle_tol, True)
        if same_times:
            tail = min(coarse["x"].shape[1], 8)
            dx = np.abs(coarse["x"][:, -tail:] - fine["x"][:, -tail:]).max(axis=1)
            dv = np.abs(coarse["v"][:, -tail:] - fine["v"][:, -tail:]).max(axis=1)
            tol = sample_tol * _scale(fine["x"], fine["v"])
            samples_ok = (dx <= tol) & (dv <= tol)
            aperiodic_ok = coarse["regime"] == int(Regime.CHAOTIC)
        else:
            periodic = coarse["regime"] == int(Regime.PERIODIC)
            per = np.where(periodic & same, coarse["period"], 0)
            ft = fine["tail"]
            tol = sample_tol * _scale(ft[..., 0], ft[..., 1])
            samples_ok = _cycle_distance(coarse["tail"], ft, per) <= tol
            aperiodic_ok = ~periodic
    ok = same & np.where(esc, te_ok, lle_ok & (aperiodic_ok | samples_ok))
    return ok
