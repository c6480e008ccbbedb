"""Adaptive against fixed durations on the README's Lyapunov example and a Fig. 15 basin, in one run.

Grids (issue 15, must-show 4):

* ``readme``: the README's Python example, a lyapunov map of F in [0, 3] (60) x Omega in
  [0.8, 1.4] (30) from x0 = v0 = 0, periods = 300, the Fig. 7 parameters otherwise (defaults);
* ``fig15``: a basin over x0, v0 in [-2, 2] (``--size`` points a side; 100 in the issue) at
  Fig. 15's parameters (Fig. 9 set, F = 10, Omega = 3).

Both at the kinds' settings (``samples`` = 1, as the lyapunov and basin kinds fix it; every other
option at its default, the half-step check on its 10 % sample included). Runs, in one process:

* ``fixed``: duration = fixed (today's 300 transient + 300 recorded periods);
* ``adaptive``: the default, duration = adaptive; and for the basin the same with the default
  sensitivity twins (``final_state_sensitivity``: what basin jobs will run for every point);
* ``long``: duration = fixed with 4700 + 300 = 5000 periods, the reference labels.

The fixed and adaptive runs alternate ``--repeat`` times; the best wall and process-CPU times are
reported with their ratios (the machine is shared: CPU time is the steadier measure). Label
differences against ``long`` (regime and period) are split into *flagged* points (sensitive:
the twin reached another outcome; resolved = 0: the half-step check disagreed; or labelled
unsettled) and unflagged ones. Twins are computed for both grids, for the split.

    nice -n 5 python benchmarks/settle.py [--size 100] [--repeat 1] [--json out.json]

Measured (commit b415706, --size 100 --repeat 1, this shared 2-core machine at load 4-6, so CPU
time is the figure to trust; wall in brackets):

* README example (1800 points): fixed 1.93 s, adaptive 1.15 s CPU: 0.60x (0.60x wall); with
  twins 0.96x. Unsettled 1 point (0.06 %). Against 5000 periods: 4 differences, unflagged,
  all period 1 here and period 4 or 7 there at F = 0.0508, Omega = 1.34-1.40: DOP853 Newton
  shooting finds attracting period-1 foci (|mu| = 0.9988, rotation 0.26-0.29 per period) within
  2.4e-8 of our cycle points; the 5000-period window, not yet converged, sees the near-return
  after 4 or 7 periods. Fixed windows: 109 differences, 94 unflagged (74 quasi-periodic
  that are periodic, 16 quasi-periodic or weakly chaotic that escape).
* Fig. 15 basin (10000 points): fixed 49.0 s, adaptive 31.2 s CPU: 0.64x (0.64x wall); with
  twins 1.20x. Against 5000 periods: 1 difference, flagged (sensitive, and unsettled: a
  repelling period-2 cycle); fixed windows: 373, 230 unflagged (144 quasi-periodic and 83
  chaotic that are periodic, 3 chaotic that escape). Sensitive share 26.7 %; one attractor
  (period 4, fraction 0.657 +- 0.005, lle -0.0184), escape 0.343 (0.711 and 0.289 without the
  sensitive points); S_b = 0.570, S_bb = 0.576 (396 of 400 boxes on the boundary).
* Both grids: adaptive/fixed 0.635x CPU, 0.641x wall.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed copy

import rayduff_kernels as rk  # noqa: E402

FIG7 = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0}
FIG15 = {"eps": 1.0, "mu": 1e-4, "beta": 0.5, "k1": 0.5, "k2": 0.5, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
         "Omega": 3.0, "F": 10.0}


def grids(size: int) -> dict[str, tuple[dict, dict]]:
    F, W = np.meshgrid(np.linspace(0, 3, 60), np.linspace(0.8, 1.4, 30), indexing="ij")
    x0, v0 = np.meshgrid(np.linspace(-2, 2, size), np.linspace(-2, 2, size), indexing="ij")
    return {
        "readme": (dict(FIG7, F=F, Omega=W, x0=0.0, v0=0.0), {"periods": 300, "samples": 1}),
        "fig15": (dict(FIG15, x0=x0, v0=v0), {"samples": 1}),
    }


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def differences(run: dict, long: dict, sensitive: np.ndarray) -> dict:
    diff = (run["regime"] != long["regime"]) | (run["period"] != long["period"])
    flag_s = sensitive == 1
    flag_r = run["resolved"] == 0
    flag_u = run["regime"] == rk.Regime.UNSETTLED
    flagged = flag_s | flag_r | flag_u
    pairs = {}
    for a, b in zip(run["regime"][diff & ~flagged].ravel(), long["regime"][diff & ~flagged].ravel()):
        key = f"{rk.Regime(int(a)).name.lower()}->{rk.Regime(int(b)).name.lower()}"
        pairs[key] = pairs.get(key, 0) + 1
    return {
        "points": int(diff.size), "differ": int(diff.sum()), "differ_flagged": int((diff & flagged).sum()),
        "differ_unflagged": int((diff & ~flagged).sum()),
        "flagged_by": {"sensitive": int((diff & flag_s).sum()), "resolved_0": int((diff & flag_r).sum()),
                       "unsettled": int((diff & flag_u).sum())},
        "unflagged_kinds (run->long)": pairs,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=100, help="basin points a side (issue: 100)")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    rk.simulate(dict(FIG7, F=[0.1, 0.2]), {"periods": 4, "samples": 1})  # load the compiled kernels
    rk.simulate(dict(FIG7, F=[0.1, 0.2]), {"periods": 4, "samples": 1, "duration": "fixed"})
    report = {}
    totals = {"fixed": [0.0, 0.0], "adaptive": [0.0, 0.0]}
    for name, (params, opts) in grids(args.size).items():
        best = {}
        for _ in range(args.repeat):
            for dur in ("fixed", "adaptive"):
                out, w, c = timed(lambda: rk.simulate(params, dict(opts, duration=dur)))
                b = best.setdefault(dur, [np.inf, np.inf, None])
                b[0], b[1], b[2] = min(b[0], w), min(b[1], c), out
        twin_run, tw, tc = timed(lambda: rk.final_state_sensitivity(params, opts))
        long, lw, lc = timed(lambda: rk.simulate(params, dict(opts, duration="fixed", transient_periods=4700,
                                                              periods=300)))
        fixed, adaptive = best["fixed"][2], best["adaptive"][2]
        sens = twin_run["sensitive"]
        assert np.array_equal(twin_run["points"]["regime"], adaptive["regime"])  # lanes are independent
        n = adaptive["regime"].size
        entry = {
            "points": n,
            "wall_s": {"fixed": round(best["fixed"][0], 2), "adaptive": round(best["adaptive"][0], 2),
                       "adaptive_with_twins": round(tw, 2), "long": round(lw, 2)},
            "cpu_s": {"fixed": round(best["fixed"][1], 2), "adaptive": round(best["adaptive"][1], 2),
                      "adaptive_with_twins": round(tc, 2), "long": round(lc, 2)},
            "ratio_adaptive_over_fixed": {"wall": round(best["adaptive"][0] / best["fixed"][0], 3),
                                          "cpu": round(best["adaptive"][1] / best["fixed"][1], 3)},
            "ratio_adaptive_with_twins_over_fixed": {"wall": round(tw / best["fixed"][0], 3),
                                                     "cpu": round(tc / best["fixed"][1], 3)},
            "periods_run_mean": {"fixed": float(fixed["periods_run"].mean()),
                                 "adaptive": float(adaptive["periods_run"].mean())},
            "regimes": {k: np.bincount(r["regime"].ravel(), minlength=len(rk.Regime)).tolist()
                        for k, r in (("fixed", fixed), ("adaptive", adaptive), ("long", long))},
            "unsettled_share_adaptive": float((adaptive["regime"] == rk.Regime.UNSETTLED).mean()),
            "sensitive_share": float((sens == 1).mean()),
            "vs_long": {"adaptive": differences(adaptive, long, sens), "fixed": differences(fixed, long, sens)},
        }
        tab = rk.catalogue_table(twin_run["catalogue"])
        entry["attractors"] = [{"kind": rk.Regime(int(k)).name.lower(), "period": int(p), "fraction": round(float(f), 4),
                                "stderr": round(float(s), 4), "lle": round(float(l), 5)}
                               for k, p, f, s, l in zip(tab["kind"], tab["period"], tab["fraction"],
                                                        tab["fraction_stderr"], tab["lle"])] if name == "fig15" else None
        if name == "fig15":
            ids = twin_run["attractor"].reshape(adaptive["regime"].shape)
            entry["basin_entropy"] = rk.basin_entropy(ids)
            fr = rk.basin_fractions(ids, sens)
            entry["fractions"] = {str(int(o)): [round(float(a), 4), round(float(b), 4)]
                                  for o, a, b in zip(fr["outcome"], fr["fraction"], fr["fraction_robust"])}
        for dur in totals:
            totals[dur][0] += best[dur][0]
            totals[dur][1] += best[dur][1]
        report[name] = entry
        print(json.dumps({name: entry}), flush=True)
    report["total_ratio_adaptive_over_fixed"] = {"wall": round(totals["adaptive"][0] / totals["fixed"][0], 3),
                                                 "cpu": round(totals["adaptive"][1] / totals["fixed"][1], 3)}
    print(json.dumps({"total_ratio_adaptive_over_fixed": report["total_ratio_adaptive_over_fixed"]}))
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
