"""The settling tests of adaptive duration: when a transient ends and when an averaging window may stop.

Every test reads one trajectory's own stroboscopic samples z_n = (x(nT), v(nT)) (a ring buffer
per lane) and nothing else, so an outcome never depends on the lane, batch or chunk.
Options are those of :class:`rayduff_kernels.options.ScanOptions` (defaults in brackets).

Transient (:mod:`rayduff_kernels.adaptive` runs these after every forcing period):

* **Recurrence** (:func:`recurrence`), for p = 1, 2, ..., ``max_period`` [16], smallest first
  (the full test runs once per cycle, for the p whose last residual r_p(n) is within
  tolerance, and not for multiples of a p that failed it).
  With r_p(n) = max(|x_n - x_{n-p}|, |v_n - v_{n-p}|) and tol = ``periodic_tol`` [1e-4] *
  (1 + the largest |x|, |v| of the last p samples), period p is accepted when
  - R1 = max r_p over the last C*p periods is <= tol (C = ``settle_cycles`` [4] cycles), and
  - the orbit converges onto the cycle: R1 <= 1e-6 * tol (round-off level), or the residual
    shrank against R0, the max over the C*p periods before, and the estimated distance to the
    cycle, R1 / (1 - (R1/R0)^(1/C)) (a geometric series of the per-cycle contraction), is
    <= ``SETTLE_DISTANCE_FACTOR`` [100] * tol.
    DESIGN CHOICE: a recurrence within tolerance alone is what a fixed window checks, and an
    orbit still drifting passes it; the contraction makes it a convergence. The orbit need
    not be *at* its cycle: the averaging window puts the cycle's points there by a Newton
    step with the tangent vectors' monodromy (:func:`rayduff_kernels.adaptive._newton_cycle`,
    the ``cycle`` output). Waiting until the distance itself is below tol cost 1000 periods
    per periodic orbit on the README example (contraction 0.99-0.998 per period), and 11 of
    its 1800 points ran out of the 5000-period budget.
  - Then the smallest divisor d of p whose residual over the last C*d periods is within
    tol + 2 * min(distance estimate, tol) replaces p (and the window's Newton-corrected cycle
    is reduced the same way, :func:`rayduff_kernels.scan.tail_length`'s neighbour `_cycles`): a period-1 orbit approached through a multiplier
    near -1 passes the p = 2 test long before the p = 1 one (its period-2 residual is
    (1 - mu^2) times smaller), and must still be labelled period 1.
* **Stationarity** (:func:`ks_agree`), every W = ``settle_window`` [64] periods once 2W samples
  exist: the last two windows of W samples each agree in distribution when the two-sample
  Kolmogorov-Smirnov statistic D of x, that of v and that of the radius hypot(x, v) are all
  <= c(a) * sqrt(2/W), with a = ``settle_alpha``/3 per statistic (Bonferroni: the three have
  level <= settle_alpha [0.01]) and c(a) = sqrt(-ln(a/2)/2) (the asymptotic critical value,
  :func:`ks_critical`; 0.31 for W = 64). DESIGN CHOICE: the radius is tested because x and
  v alone miss a slow growth: at the README quickstart's F = 0.05 from rest (an escape
  after 727 periods), windows of 64 periods 64 apart give D = 0.16-0.22 in x and v but
  0.48-0.55 in the radius.
  Strobe samples are serially correlated, so the nominal level is approximate: on a torus
  (equidistributed rotation) the test is conservative, it accepts; on chaotic orbits it
  rejects more often than the level says, which delays settling, never mislabels.
* **Escape**, checked every period by the integrator.
* Budget: a trajectory unsettled after ``max_transient_periods`` [5000] periods is averaged
  and labelled unsettled.

Averaging window (after ``warmup_periods`` [20] periods that align the tangent vectors):
blocks of L = ``lle_block_periods`` [10] periods; the standard error of the largest exponent
is the standard deviation of the block means over sqrt(blocks) (batch means, Welford's
update). At each block end the window stops when it has at least its minimum length
(max(``samples``, (C+1) p, 5 p) for period p: five per-cycle Floquet estimates; max(``samples``,
5 L, 4W) for an aperiodic orbit, long enough for the contraction check below to see a slow focus;
never more than ``periods``) and either the standard error is <= ``lle_stderr_target`` [1e-3] (not for
unsettled orbits) or the window reached ``periods`` [300] periods. It then checks itself:

* a periodic orbit must pass the recurrence test again (its period may shrink to a divisor);
* an aperiodic orbit must not pass the recurrence test (it became periodic), its first and
  last W samples must agree by the same KS test (a drift over the window: the slow escapes of
  the README quickstart grow 20 % per 100 periods), a torus candidate (lle not significantly
  positive) must not be contracting (:func:`contracting`: for some p <= max_period the largest
  residual r_p over the last W samples below ``CONTRACTION_RATIO`` [0.9] times that over the
  first W: a focus being approached), and lle + 3 SE must be >= 0 (an lle
  significantly below zero means a periodic attractor not yet reached: such an orbit may then
  settle only by recurrence).

Chaos confirmation: an aperiodic orbit whose window ends with lle - 3 SE > 0 (a chaotic or
weakly chaotic candidate) keeps running, state only, until ``chaos_confirm_periods`` [5000]
periods in all, its window's numbers kept: an escape (a chaotic transient that leaves) or a
recurrence (one that falls onto a cycle, then averaged anew) replaces them.

A window that fails its check sends the trajectory back to the transient (its periods count
towards ``max_transient_periods``); one that fails with the budget spent is unsettled.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["ks_critical", "recurrence", "ks_agree", "ks_statistic", "ring_copy", "ring_length", "contracting",
           "ROUNDOFF_FRACTION", "CONTRACTION_RATIO", "SETTLE_DISTANCE_FACTOR"]

#: The transient ends once the estimated distance to the cycle is at most this many tolerances.
SETTLE_DISTANCE_FACTOR = 100.0
#: Residuals at or below this fraction of the tolerance count as converged (round-off level).
ROUNDOFF_FRACTION = 1e-6
#: A window's recurrence residuals "shrink" when their maximum over its last W samples is below
#: this fraction of the maximum over its first W (for some p <= max_period).
CONTRACTION_RATIO = 0.9


def ring_length(settle_window: int, settle_cycles: int, max_period: int) -> int:
    """Samples a lane keeps: two stationarity windows, or the (2C+1) p_max samples of the
    recurrence test, rounded up to a power of two (ring positions are ``t & (length - 1)``:
    an integer division per access cost more than the period's RK4 steps)."""
    need = max(2 * settle_window, (2 * settle_cycles + 1) * max_period)
    return 1 << (need - 1).bit_length()


def ks_critical(alpha: float, n: int, m: int) -> float:
    """Asymptotic two-sample Kolmogorov-Smirnov critical value of D at level ``alpha`` for
    samples of sizes ``n`` and ``m``: sqrt(-ln(alpha/2)/2) * sqrt((n+m)/(n*m))."""
    return math.sqrt(-0.5 * math.log(alpha / 2.0)) * math.sqrt((n + m) / (n * m))


@njit(cache=True)
def ks_statistic(a, b):
    """Two-sample Kolmogorov-Smirnov statistic sup |F_a - F_b| (ties handled exactly); sorts copies."""
    sa = np.sort(a)
    sb = np.sort(b)
    na = sa.shape[0]
    nb = sb.shape[0]
    i = 0
    j = 0
    d = 0.0
    while i < na and j < nb:
        t = sa[i] if sa[i] <= sb[j] else sb[j]
        while i < na and sa[i] <= t:
            i += 1
        while j < nb and sb[j] <= t:
            j += 1
        diff = abs(i / na - j / nb)
        if diff > d:
            d = diff
    return d


@njit
def ring_copy(out, ring, l, start, w, mask):
    """``out[:w]`` = the ``w`` samples of lane ``l``'s ring (row ``l`` of ``ring``, length
    ``mask`` + 1, a power of two) from sample index ``start``."""
    for k in range(w):
        out[k] = ring[l, (start + k) & mask]


@njit(cache=True)
def ks_agree(ax, bx, av, bv, w, crit, ra, rb_):
    """Whether samples a and b (``w`` each; x in ``ax``, ``bx``, v in ``av``, ``bv``) agree in
    distribution: the KS statistics of x, of v and of the radius hypot(x, v) all at most
    ``crit`` (:func:`ks_critical`). ``ra``, ``rb_``: scratch arrays of at least ``w``."""
    if ks_statistic(ax[:w], bx[:w]) > crit:
        return False
    if ks_statistic(av[:w], bv[:w]) > crit:
        return False
    for k in range(w):
        ra[k] = math.hypot(ax[k], av[k])
        rb_[k] = math.hypot(bx[k], bv[k])
    return ks_statistic(ra[:w], rb_[:w]) <= crit


@njit
def _res(rx, rv, l, t, p, mask):
    a = abs(rx[l, t & mask] - rx[l, (t - p) & mask])
    b = abs(rv[l, t & mask] - rv[l, (t - p) & mask])
    return a if a > b else b


@njit
def _size(rx, rv, l, t, n, mask):
    """The largest |x| or |v| among the last ``n`` samples of lane ``l``'s ring, up to index ``t``."""
    size = 0.0
    for k in range(n):
        ax = abs(rx[l, (t - k) & mask])
        av = abs(rv[l, (t - k) & mask])
        if ax > size:
            size = ax
        if av > size:
            size = av
    return size


@njit
def recurrence(rx, rv, l, cnt, mask, max_period, cycles, ptol, every_period, contraction):
    """The settled period of lane ``l``'s ring (rows ``l`` of ``rx``, ``rv``; ``cnt`` samples
    pushed so far, sample t at position t & ``mask``, the ring's length less one, a power of
    two); -1 when some p's last residual is within tolerance but its full test failed (a
    recurrence in progress: the stationarity test then waits); 0 otherwise. Only a p whose
    last residual is within an upper bound of the tolerance gets the full test, and not the
    multiples of a p that failed it (they converge alike); unless ``every_period``, a full
    test runs once per cycle (when ``cnt`` is a multiple of p): the per-period cost stays far
    below the period's RK4 steps (at Fig. 15's 112 steps per period, testing every p every
    period cost 4x the integration). ``contraction``: require the distance estimate (the
    transient's test); without it R1 <= tol says the orbit repeats (the window's checks: the
    contraction estimate of one instant flickers where the multipliers are a complex pair)."""
    t = cnt - 1
    # an upper bound of every p's tolerance, for a cheap first filter
    tol_top = ptol * (1.0 + _size(rx, rv, l, t, min(max_period, cnt), mask))
    failed = 0  # the smallest p whose full test failed: its multiples converge alike, skipped
    near = False
    for p in range(1, max_period + 1):
        lp = cycles * p
        need = (2 * lp + p) if contraction else (lp + p)
        if cnt < need or need > mask + 1:
            return 0
        if failed > 0 and p % failed == 0:
            continue
        if not (_res(rx, rv, l, t, p, mask) <= tol_top):  # NaN fails too
            continue
        near = True
        if not every_period and cnt % p != 0:
            continue
        tol = ptol * (1.0 + _size(rx, rv, l, t, p, mask))
        r1 = 0.0
        for k in range(lp):
            r = _res(rx, rv, l, t - k, p, mask)
            if r > r1:
                r1 = r
        dist = tol * ROUNDOFF_FRACTION
        ok = r1 <= tol
        if not contraction:
            dist = r1
        elif ok and r1 > ROUNDOFF_FRACTION * tol:
            r0 = 0.0
            for k in range(lp, 2 * lp):
                r = _res(rx, rv, l, t - k, p, mask)
                if r > r0:
                    r0 = r
            ok = r0 > r1
            if ok:
                rho = (r1 / r0) ** (1.0 / cycles)
                dist = r1 / (1.0 - rho)
                ok = dist <= SETTLE_DISTANCE_FACTOR * tol
        if not ok:
            if failed == 0:
                failed = p
            continue
        # the smallest divisor whose points repeat within what this distance allows
        for d in range(1, p):
            if p % d != 0:
                continue
            rd = 0.0
            for k in range(cycles * d):
                r = _res(rx, rv, l, t - k, d, mask)
                if r > rd:
                    rd = r
            if rd <= tol + 2.0 * min(dist, tol):
                return d
        return p
    return -1 if near else 0


@njit
def contracting(fx, fv, rx, rv, l, cnt, w, mask, max_period, ratio):
    """Whether some p <= ``max_period`` has its largest residual r_p over the last ``w`` samples of
    lane ``l``'s ring below ``ratio`` times its largest over the window's first ``w`` samples
    (rows ``l`` of ``fx``, ``fv``): an orbit converging onto a cycle. On a torus r_p is a
    quasi-periodic function of the phase, its maximum over w samples the same in both."""
    t = cnt - 1
    for p in range(1, min(max_period, w - 1) + 1):
        first = 0.0
        for k in range(p, w):
            a = abs(fx[l, k] - fx[l, k - p])
            b = abs(fv[l, k] - fv[l, k - p])
            r = a if a > b else b
            if r > first:
                first = r
        last = 0.0
        for k in range(w - p):
            r = _res(rx, rv, l, t - k, p, mask)
            if r > last:
                last = r
        if last < ratio * first:
            return True
    return False
