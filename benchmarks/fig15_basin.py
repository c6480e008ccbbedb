"""The Fig. 15 basin through the service at default settings: wall time and regime fractions.

One `rayduff serve --workers 2` on loopback (benchmarks/_harness.py), a warm-up job, then one
``basin`` job at the paper's Fig. 15 parameters (the Fig. 9 set, F = 10, Omega = 3) over x0, v0
in [-``--half``, ``--half``] (2: benchmarks/refine.py's window), ``--n`` points a side, every
option at its default except ``--step-control`` (and ``fresh``, which benchmarks/_harness.py sets
on every job: computed, never served from the result cache; checked). The job's status is
printed as it runs; a job still running after ``--limit`` seconds is dismissed (its chunks done
so far printed), so the two controls can be compared within a bounded time.

    python benchmarks/fig15_basin.py [--n 512] [--half 2] [--step-control step|period] [--limit 1200]

Measured on this project's shared 2-core machine (niced, issue 17's commit), 512 x 512:

* step_control step (default): successful in 272 s (358 tasks); regimes: escaped 33.94 %,
  periodic 66.05 %, unsettled 0.01 %; half-step check: 26116 points checked, 16104 agree,
  10012 do not (the chaotic transients' escape times). After the merge of main's attractor
  ids in basin jobs (359 tasks: the chunks, check tasks and the attractor merge): 306 s, load
  average 1.4-3.5, the same regime fractions and check counts.
* step_control period (the control before issue 17), run right after with ``--limit 300``:
  151 of the 358 tasks done at 300 s (42 %; 68 at 100 s, where step had ~180), dismissed. The
  machine's load average was 4-6 during this run (other work) and 1.3-2.8 just before the step
  run, so the ratio is rough; the kernels' side-by-side figures are in benchmarks/kernels.py.
* Issue 20 (twins stopped at their point's cycle, kernels compiled in a shared run_period),
  ``--n 512 --half 3`` (issue 20's window, [-3, 3]^2), load average about 1: successful in
  300 s (360 tasks); escaped 45.91 %, periodic 54.08 %, unsettled 0.01 %; half-step check
  26272 points, 17670 agree. Issue 20's goal, 90 s, is not met.
* Issue 20 again, the same window, back to back on an idle machine (load average 1-2): 238.5 s
  at b8c5ea7; 219.5 s at 3b5fd73 (a chunk's kernel calls one per step count); 217.7 s at
  d790b27 (also the runs without the error estimate, which leave Fig. 15's cost as it was). The
  same regime fractions in all three; the half-step check: 17670 of 26272 agree at b8c5ea7 and
  3b5fd73, 17668 at d790b27 (the rate bound accepts, rarely, a run the estimate would have
  refined). The goal, 90 s, is not met.
* Issue 20, d6fe151 (narrowed step widths, check tasks of up to a chunk's points: 283 tasks, not
  360; twins of escaped points stopped at a neighbour's cycle), the same window, idle machine:
  226.8 s; the same regime fractions and check counts (17 668 agree).
* Issue 20, b2bd1e3 (the step loops without register spills, a narrowed set's long runs, the
  numba cache keyed by the kernels' sources), the same window, idle machine: 180.1 s, 283 tasks;
  the same regime fractions and check counts. Not run beside d6fe151 (226.8 s, a session
  earlier). A run 25 minutes before, whose workers loaded the previous session's kernels from a
  stale cache (see b2bd1e3), took 205.6 s. The goal, 90 s, is not met.
* Issue 20, a4390d3 (a failed run skips the split its own estimate says it would fail), the same
  window, on a faster machine than the figures above (AMD EPYC Zen 5; its C reference kernel
  reads 5.4e8 plain steps/s against 2.3e8), back to back: 130.1 s at a4390d3, 138.6 s at
  47d77bd; 283 tasks, the same regime fractions (escaped 45.91 %, periodic 54.08 %, unsettled
  0.01 %) and check counts (17 668 of 26 272 agree) in both. The goal, 90 s, is not met.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed copy

from _harness import Server, TERMINAL, check_computed, submit  # noqa: E402

FIG15 = {"eps": 1.0, "mu": 1e-4, "beta": 0.5, "k1": 0.5, "k2": 0.5, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
         "Omega": 3.0, "F": 10.0}
REGIMES = {0: "escaped", 1: "periodic", 2: "quasiperiodic", 3: "chaotic", 4: "unsettled", 5: "weakly_chaotic"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=512)
    ap.add_argument("--half", type=float, default=2.0)
    ap.add_argument("--step-control", choices=("step", "period"), default="step")
    ap.add_argument("--limit", type=float, default=1200.0)
    args = ap.parse_args()
    axis = {"start": -args.half, "stop": args.half, "num": args.n}
    inputs = {"params": FIG15, "axes": {"x0": axis, "v0": axis},
              "options": {"step_control": args.step_control}}
    with Server(2, ["--max-points", str(max(1_000_000, args.n ** 2))]) as srv, \
            httpx.Client(base_url=srv.url, timeout=60) as c:
        warm = submit(c, "lyapunov", {"params": {"x0": 0.5}, "axes": {"F": {"values": [0.5, 1.0]}},
                                      "options": {"transient_periods": 2, "periods": 2}})
        while c.get(f"/jobs/{warm}", params={"wait": 5}).json()["status"] not in TERMINAL:
            pass
        t0 = time.perf_counter()
        job = submit(c, "basin", inputs)
        while True:
            info = c.get(f"/jobs/{job}", params={"wait": 20}).json()
            elapsed = time.perf_counter() - t0
            print(json.dumps({"seconds": round(elapsed, 1), "status": info["status"],
                              "tasks_done": info.get("chunksDone"), "tasks": info.get("chunks")}), flush=True)
            if info["status"] in TERMINAL:
                check_computed(info)
                break
            if elapsed > args.limit:
                c.delete(f"/jobs/{job}")
                print(json.dumps({"dismissed_after_seconds": round(elapsed, 1)}), flush=True)
                return
        import xarray as xr

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = xr.open_zarr(f"{srv.url}/jobs/{job}/zarr").load()
    reg = ds["regime"].values
    u, k = np.unique(reg, return_counts=True)
    print(json.dumps({
        "step_control": args.step_control, "shape": list(reg.shape), "seconds": round(elapsed, 1),
        "status": info["status"],
        "regime_fractions": {REGIMES.get(int(a), str(a)): round(float(b) / reg.size, 4) for a, b in zip(u, k)},
        "resolved": {int(a): int(b) for a, b in zip(*np.unique(ds["resolved"].values, return_counts=True))},
    }), flush=True)


if __name__ == "__main__":
    main()
