"""Continuation of a 500-point branch beside the same branch solved point by point, in one run.

Workload: Fig. 1 parameters (eps = 1, alpha = 0, beta = k1 = k2 = mu = 0.5, lambda = 1),
gamma = +1, F = 0.3, the period-1 orbit grown from the equilibrium at Omega = 0.5, followed
in Omega for 500 points (ds_max = 0.02; it passes a Neimark-Sacker point and both folds of
the resonance curve) at 629 RK4 steps per period, one core, with the defaults: bifurcation
detection and location, and the half-step resolution check of every point.

The same 500 values of Omega are then solved one at a time, one orbit each:

- ``fresh_newton_from_hb``: what a scan does without continuation (the amplitude kind's
  route): harmonic balance at that value (:func:`harmonic_balance.solve_point`, all its
  solutions), the one whose state at t = 0 is nearest the continuation's orbit, Newton
  shooting from it (single.period_map, as the HB stability shooting; steps limited as
  there) to the same tolerance, and the multipliers. Timed as a whole and split into HB
  and Newton;
- ``newton_from_previous``: the same Newton from the previous value's converged orbit
  (natural parameter stepping, no predictor, no detection, no check): the cheapest
  point-by-point route, which cannot pass a fold (past one it lands on another branch or
  fails).

The continuation is also timed with ``check="bifurcations"`` (no per-point half-step
check: the baselines check nothing). For each: CPU time per point (this process, one thread), period-map evaluations per point,
and how many points reproduce the continuation's orbit (|dz| < 1e-7). Rounds alternate the order; the best time of each
method over the rounds and the median of each round's own ratios are printed (this
machine is shared: compare only figures from one run).

    python benchmarks/continuation.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed copy

from rayduff_kernels.continuation import ContinuationOptions, continue_orbit, seed_from_state  # noqa: E402
from rayduff_kernels.continuation.spectrum import multipliers  # noqa: E402
from rayduff_kernels.harmonic_balance import solve_point  # noqa: E402
from rayduff_kernels.model import resolve_fields  # noqa: E402
from rayduff_kernels.rhs import coefficient_rows  # noqa: E402
from rayduff_kernels.single import period_map  # noqa: E402

PARAMS = dict(eps=1.0, alpha=0.0, beta=0.5, k1=0.5, k2=0.5, mu=0.5, gamma=1.0, F=0.3, **{"lambda": 1.0})
BOUNDS = (0.5, 3.0)
POINTS = 500
# DESIGN CHOICE: CPU time of this process, not wall time: on this shared 2-core machine the
# wall time of one 0.3 s run moved by 2x between neighbouring runs (other engineers' jobs);
# everything measured here runs in this one thread, so its CPU time is the work done.
CLOCK = time.process_time
OPTIONS = ContinuationOptions(ds_max=0.02, max_points=POINTS)


def run_continuation(options=OPTIONS):
    seed = seed_from_state({**PARAMS, "Omega": BOUNDS[0]}, 0.0, 0.0, options=options)
    t0 = CLOCK()
    br = continue_orbit(seed, "Omega", BOUNDS, options=options)
    return CLOCK() - t0, br


#: the same, with the per-point half-step check left out (bifurcations still relocated at
#: half the step): the work the point-by-point baselines do, plus detection
UNCHECKED = OPTIONS.replace(check="bifurcations")


def _coefficients(W: float) -> np.ndarray:
    _, table = resolve_fields({**PARAMS, "Omega": float(W)})
    return np.ascontiguousarray(coefficient_rows(table)[:, 0])


def newton_shooting(c: np.ndarray, W: float, n: int, z: np.ndarray, max_step: float = math.inf):
    """Newton on Phi(z) - z = 0 with single.period_map (the monodromy-only kernel that
    harmonic balance's stability shooting uses, the fastest one here), accepted at the
    continuation's own tolerance: |r| (x, v/Omega) <= newton_tol*(1 + |z|). Returns
    (z, M, evaluations) or None."""
    tol = OPTIONS.newton_tol
    z = z.copy()
    for it in range(1, 42):
        x1, v1, M, escaped = period_map(z[0], z[1], c, W, n, OPTIONS.escape_radius)
        if escaped:
            return None
        r = np.array([x1 - z[0], v1 - z[1]])
        if max(abs(r[0]), abs(r[1]) / W) <= tol * (1.0 + max(abs(z[0]), abs(z[1]) / W)):
            return z, M, it
        try:
            dz = np.linalg.solve(M - np.eye(2), -r)
        except np.linalg.LinAlgError:
            return None
        size = math.hypot(dz[0], dz[1] / W)
        if size > max_step:
            dz *= max_step / size
        z = z + dz
    return None


def run_fresh_from_hb(br):
    """HB + Newton at each value; returns (total s, hb s, newton s, evaluations, same, failed)."""
    t_hb = t_newton = 0.0
    evals = same = failed = 0
    n = br.steps_per_period
    for W, x, v in zip(br.values, br.x, br.v):
        t0 = CLOCK()
        c = _coefficients(W)
        sols = solve_point(c, float(W))
        starts = [np.array([xi + a, W * b]) for a, b, xi in sols]
        k = int(np.argmin([math.hypot(z[0] - x, (z[1] - v) / W) for z in starts]))
        a, b, _ = sols[k]
        t1 = CLOCK()
        res = newton_shooting(c, float(W), n, starts[k], max_step=0.5 * math.hypot(a, b) + 0.1)
        if res is not None:
            multipliers(res[1])
        t2 = CLOCK()
        t_hb += t1 - t0
        t_newton += t2 - t1
        if res is None:
            failed += 1
            continue
        evals += res[2]
        same += bool(np.max(np.abs(res[0] - [x, v])) < 1e-7)
    return t_hb + t_newton, t_hb, t_newton, evals, same, failed


def run_from_previous(br):
    """Newton from the previous value's orbit; returns (s, evaluations, same, failed)."""
    n = br.steps_per_period
    z = np.array([br.x[0], br.v[0]])
    evals = same = failed = 0
    t0 = CLOCK()
    for W, x, v in zip(br.values, br.x, br.v):
        res = newton_shooting(_coefficients(W), float(W), n, z)
        if res is None:
            failed += 1
            continue
        multipliers(res[1])
        evals += res[2]
        same += bool(np.max(np.abs(res[0] - [x, v])) < 1e-7)
        z = res[0]
    return CLOCK() - t0, evals, same, failed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    _, br = run_continuation()          # compile (or load from the disk cache) outside the timing
    _, br_unchecked = run_continuation(UNCHECKED)
    assert np.array_equal(br.values, br_unchecked.values)
    run_fresh_from_hb(br)
    run_from_previous(br)
    assert len(br) == POINTS, (len(br), br.stop_reason)
    rounds = []
    for r in range(args.repeat):
        order = ("cont", "unchecked", "hb", "prev") if r % 2 == 0 else ("prev", "hb", "unchecked", "cont")
        out = {}
        for what in order:
            if what == "cont":
                out["cont"] = run_continuation()[0]
            elif what == "unchecked":
                out["unchecked"] = run_continuation(UNCHECKED)[0]
            elif what == "hb":
                out["hb"] = run_fresh_from_hb(br)
            else:
                out["prev"] = run_from_previous(br)
        rounds.append(out)
    per = 1e3 / POINTS  # ms per point
    best_cont = min(o["cont"] for o in rounds)
    best_unchecked = min(o["unchecked"] for o in rounds)
    best_hb = min(rounds, key=lambda o: o["hb"][0])["hb"]
    best_prev = min(rounds, key=lambda o: o["prev"][0])["prev"]
    print(json.dumps({
        "workload": {"points": POINTS, "parameter": "Omega", "bounds": BOUNDS, "steps_per_period": br.steps_per_period,
                     "omega_reached": round(float(br.values[-1]), 4),
                     "bifurcations": [(b.kind, round(b.value, 6)) for b in br.bifurcations]},
        "continuation": {"ms_per_point": round(best_cont * per, 4),
                         "evaluations_per_point": round(float(br.newton_iterations.mean()), 3)},
        "continuation_without_per_point_check": {"ms_per_point": round(best_unchecked * per, 4)},
        "fresh_newton_from_hb": {
            "ms_per_point": round(best_hb[0] * per, 4), "hb_ms_per_point": round(best_hb[1] * per, 4),
            "newton_ms_per_point": round(best_hb[2] * per, 4),
            "evaluations_per_point": round(best_hb[3] / max(POINTS - best_hb[5], 1), 3),
            "same_orbit": best_hb[4], "failed": best_hb[5]},
        "newton_from_previous": {
            "ms_per_point": round(best_prev[0] * per, 4),
            "evaluations_per_point": round(best_prev[1] / max(POINTS - best_prev[3], 1), 3),
            "same_orbit": best_prev[2], "failed": best_prev[3]},
        "ratio_best": {
            "fresh_newton_from_hb / continuation": round(best_hb[0] / best_cont, 2),
            "its_newton_alone / continuation": round(best_hb[2] / best_cont, 2),
            "newton_from_previous / continuation": round(best_prev[0] / best_cont, 2),
            "newton_from_previous / continuation_without_per_point_check": round(best_prev[0] / best_unchecked, 2)},
        "ratio_median_of_rounds": {
            "fresh_newton_from_hb / continuation": round(statistics.median(o["hb"][0] / o["cont"] for o in rounds), 2),
            "its_newton_alone / continuation": round(statistics.median(o["hb"][2] / o["cont"] for o in rounds), 2),
            "newton_from_previous / continuation": round(statistics.median(o["prev"][0] / o["cont"] for o in rounds),
                                                         2),
            "newton_from_previous / continuation_without_per_point_check": round(
                statistics.median(o["prev"][0] / o["unchecked"] for o in rounds), 2)},
    }, indent=1))


if __name__ == "__main__":
    main()
