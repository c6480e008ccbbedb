"""Regime labels from stroboscopic samples and the largest exponent, and the half-step check.

Thresholds are options (:class:`rayduff_kernels.options.ScanOptions`):

* periodic with period p (smallest p <= ``max_period``) when every sample repeats p periods
  later: |x[n+p] - x[n]| and |v[n+p] - v[n]| <= ``periodic_tol`` * (1 + attractor size), the
  size being the largest |x| or |v| among the samples;
* otherwise chaotic when the largest exponent exceeds ``chaos_threshold``;
* otherwise quasi-periodic (bounded, not periodic within ``max_period``, exponent ~ 0 or below);
* escaped when the trajectory left the escape radius.
"""

from __future__ import annotations

import numpy as np

from .types import Regime

__all__ = ["classify", "compare_runs"]


def _scale(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        size = np.fmax(np.nanmax(np.abs(x), axis=-1, initial=0.0), np.nanmax(np.abs(v), axis=-1, initial=0.0))
    return 1.0 + size


def classify(x: np.ndarray, v: np.ndarray, lle: np.ndarray, escaped: np.ndarray, *, max_period: int,
             periodic_tol: float, chaos_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Regime codes (int8) and periods (int16) for samples ``x``, ``v`` of shape (n, samples).

    ``lle`` (n,) may be NaN (not computed): a bounded non-periodic orbit is then quasi-periodic.
    """
    n, s = x.shape
    regime = np.full(n, int(Regime.QUASIPERIODIC), dtype=np.int8)
    period = np.zeros(n, dtype=np.int16)
    tol = periodic_tol * _scale(x, v)
    undecided = ~escaped
    for p in range(1, min(max_period, s - 1) + 1):
        if not undecided.any():
            break
        dx = np.abs(x[:, p:] - x[:, :-p]).max(axis=1)
        dv = np.abs(v[:, p:] - v[:, :-p]).max(axis=1)
        hit = undecided & (dx <= tol) & (dv <= tol)
        regime[hit] = int(Regime.PERIODIC)
        period[hit] = p
        undecided &= ~hit
    with np.errstate(invalid="ignore"):
        chaotic = undecided & (lle > chaos_threshold)
    regime[chaotic] = int(Regime.CHAOTIC)
    regime[escaped] = int(Regime.ESCAPED)
    return regime, period


def compare_runs(coarse: dict, fine: dict, h: np.ndarray, *, lle_tol: float, sample_tol: float,
                 escape_tol: float) -> np.ndarray:
    """Whether each point's outcome at step h (``coarse``) agrees with step h/2 (``fine``).

    Agreement: the same regime (and period); escape times within ``escape_tol`` of the escape
    time (and at least the fine step ``h``/2);
    largest exponents within ``lle_tol``; for non-chaotic bounded orbits the last samples
    within ``sample_tol`` * (1 + attractor size) (chaotic samples diverge by nature and are
    compared through the exponent only). Returns a bool array.
    """
    same = (coarse["regime"] == fine["regime"]) & (coarse["period"] == fine["period"])
    esc = coarse["regime"] == int(Regime.ESCAPED)
    with np.errstate(invalid="ignore"):
        te_ok = np.abs(coarse["escape_time"] - fine["escape_time"]) <= np.maximum(escape_tol * fine["escape_time"], 0.5 * h)
        l1, l2 = coarse["lle"], fine["lle"]
        lle_ok = np.where(np.isfinite(l1) & np.isfinite(l2), np.abs(l1 - l2) <= lle_tol, True)
        tail = min(coarse["x"].shape[1], 8)
        dx = np.abs(coarse["x"][:, -tail:] - fine["x"][:, -tail:]).max(axis=1)
        dv = np.abs(coarse["v"][:, -tail:] - fine["v"][:, -tail:]).max(axis=1)
        tol = sample_tol * _scale(fine["x"], fine["v"])
        samples_ok = (dx <= tol) & (dv <= tol)
    chaotic = coarse["regime"] == int(Regime.CHAOTIC)
    ok = same & np.where(esc, te_ok, lle_ok & (chaotic | samples_ok))
    return ok
