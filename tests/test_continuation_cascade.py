"""A period-doubling cascade followed by continuation and branch switching, every doubling
confirmed by brute-force simulation.

The cascade is at the issue's Fig. 1 parameters with gamma = -1 (eps = 1, alpha = 0,
beta = k1 = k2 = mu = 0.5, lambda = 1, Omega = 1), F varied: the x ~ +1 orbit grown from
the equilibrium (1, 0) at F = 0 doubles at (315 RK4 steps per period; each located to
1e-9 in arclength, and moved by < 5e-9 when the step is halved)

    period  1 -> 2    F = 0.4540826135
    period  2 -> 4    F = 0.4647438799
    period  4 -> 8    F = 0.4675361771
    period  8 -> 16   F = 0.4681492469
    period 16 -> 32   F = 0.4682815511
    period 32 -> 64   F = 0.4683099252
    period 64 -> 128  F = 0.4683160040

Ratios of successive intervals (F_k - F_{k-1})/(F_{k+1} - F_k): 3.818, 4.555, 4.634,
4.663, 4.668, against Feigenbaum's delta = 4.6692. The simulated splits a quarter interval
past each doubling, 0.218, 0.0903, 0.0362, 0.0145, 0.00579, 0.00232, 0.000925, shrink by
2.42, 2.50, 2.49, 2.51, 2.50, 2.50 (Feigenbaum's alpha = 2.5029).

Reference: rayduff_kernels.simulate (the batch kernel, its own step ladder: 320 steps per
period) a quarter of an interval before and after each doubling, started near the orbit:
the strobe samples repeat every p periods before and split into two alternating sets
(period 2p) after.
"""

import numpy as np
import pytest

import rayduff_kernels as rk
from rayduff_kernels.continuation import follow_period_doublings, seed_from_state

FIG1 = dict(alpha=0.0, beta=0.5, k1=0.5, k2=0.5, mu=0.5, eps=1.0, Omega=1.0, gamma=-1.0, **{"lambda": 1.0})
FEIGENBAUM = 4.669201609
ALPHA = 2.502907875


def minimal_period(x, tol):
    """Smallest q (a power of two) with |x(n + q) - x(n)| < tol over the samples, else 0."""
    q = 1
    while 2 * q <= x.size:
        if np.max(np.abs(x[q:] - x[:-q])) < tol:
            return q
        q *= 2
    return 0


@pytest.mark.timeout(300)
def test_period_doubling_cascade_seven_doublings_confirmed_by_simulation():
    seed = seed_from_state({**FIG1, "F": 0.0}, 1.0, 0.0)
    cascade = follow_period_doublings(seed, "F", (0.0, 1.0), 7)
    assert cascade.stop_reason == "done"
    F = cascade.values
    assert [p.period for p in cascade.points] == [1, 2, 4, 8, 16, 32, 64]
    assert [b.period for b in cascade.branches] == [1, 2, 4, 8, 16, 32, 64]
    assert np.all(np.diff(F) > 0)
    for p in cascade.points:
        assert abs(p.multipliers[0] + 1) < 1e-6 and p.kind == "period_doubling"
        assert p.bracket[1] - p.bracket[0] <= 1e-9 and p.resolved == 1 and p.step_error < 1e-8
    ratios = cascade.ratios()
    assert ratios.shape == (5,)
    assert np.all(np.diff(ratios) > 0)                  # approaching from below
    assert abs(ratios[-1] - FEIGENBAUM) < 0.01          # measured 4.668
    # brute force on both sides of every doubling
    intervals = np.diff(F)
    splits = []
    for k, p in enumerate(cascade.points):
        before = intervals[k - 1] if k else 0.02
        after = intervals[k] if k < len(intervals) else intervals[-1] / FEIGENBAUM
        Fs = np.array([p.value - 0.25 * before, p.value + 0.25 * after])
        per = 2 * p.period
        opts = {"transient_periods": 300 * per, "periods": 4 * per, "samples": 4 * per, "check": "none", "duration": "fixed",
                "max_period": 4 * per}
        out = rk.simulate({**FIG1, "F": Fs, "x0": p.x + 1e-4, "v0": p.v}, opts, tangents=0)
        x = out["x"]
        assert np.all(np.isfinite(x))
        q = [minimal_period(row, 1e-9) for row in x]
        assert q == [p.period, 2 * p.period], (k, Fs, q)
        split = np.max(np.abs(x[1, p.period:] - x[1, :-p.period]))
        assert split > 1e-6
        splits.append(split)
    shrink = np.array(splits[:-1]) / np.array(splits[1:])
    assert np.all(np.abs(shrink[1:] / ALPHA - 1) < 0.02), shrink
