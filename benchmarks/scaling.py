"""The same Lyapunov map through the service with 1 and with 2 workers, and the kernels called
directly in one process on the same grid.

The map: exponents over F x Omega at the paper's Fig. 7 parameters from (x0, v0) = (0.5, 0),
with the service's default options (300 transient + 300 recorded periods, max_step 0.02, the
half-step check on a 10 % sample): 128 x 48 = 6144 trajectories, ~2e5 RK4 steps each where
they stay bounded. Options are the same for all three runs, so the results must be equal bit
for bit (checked and reported).

Reports the wall time of each (service: from the POST until the job reports successful, to a
status request the server holds until the job ends, ``GET /jobs/{id}?wait=``), the speed-up from 1 to 2 workers (target >= 1.8) and the service's
overhead against the direct kernel call (target <= 10 %). For scale it also times the grid's two
halves run directly in two processes at once: the speed-up two cores give the kernels alone on
this machine, the ceiling of the service's. Loopback only; the workers' kernels
are loaded from the numba disk cache before timing (a warm-up job), so compile time is not
counted. With ``--repeat`` each run is repeated and the best time kept (this machine is
shared and noisy; the runs alternate so noise hits all three alike); the median over rounds of
each round's own ratios is reported too, with every time. Each service runs alone.

    python benchmarks/scaling.py [--nf 128 --nomega 48 --periods 300 --repeat 1]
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

import rayduff_kernels as rk

from _harness import Server, submit, wait

FIG7 = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
        "x0": 0.5, "v0": 0.0}


def run_direct(F, Omega, options) -> tuple[float, np.ndarray]:
    t0 = time.perf_counter()
    out = rk.simulate(dict(FIG7, F=F, Omega=Omega), dict(options, samples=1))
    return time.perf_counter() - t0, out


def _half(args) -> float:
    F, Omega, options = args
    rk.simulate(dict(FIG7, F=F[:2], Omega=Omega[:, :2]), dict(options, periods=2, transient_periods=1, samples=1))
    t0 = time.perf_counter()
    rk.simulate(dict(FIG7, F=F, Omega=Omega), dict(options, samples=1))
    return time.perf_counter() - t0


def run_direct_pair(F, Omega, options) -> float:
    """The grid's two halves in two processes at once: what two cores give the kernels
    here, the ceiling of the service's speed-up (the time of the slower half)."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:  # alternate F values: two halves of about equal work
        times = pool.map(_half, [(F[0::2], Omega, options), (F[1::2], Omega, options)])
    return max(times)


def run_service(srv: Server, inputs: dict) -> tuple[float, dict, "object"]:
    import xarray as xr

    with httpx.Client(base_url=srv.url, timeout=30) as c:
        t0 = time.perf_counter()
        job = submit(c, "lyapunov", inputs)
        info = wait(c, job)
        elapsed = time.perf_counter() - t0
        assert info["status"] == "successful", info
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(f"{srv.url}/jobs/{job}/zarr").load()
    return elapsed, info, ds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nf", type=int, default=128)
    ap.add_argument("--nomega", type=int, default=48)
    ap.add_argument("--periods", type=int, default=300, help="transient periods, and recorded periods")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    axes = {"F": {"start": 0.0, "stop": 3.0, "num": args.nf}, "Omega": {"start": 0.8, "stop": 1.4, "num": args.nomega}}
    options = {"transient_periods": args.periods, "periods": args.periods}
    inputs = {"params": FIG7, "axes": axes, "options": options}
    F = np.linspace(0.0, 3.0, args.nf)[:, None]
    Omega = np.linspace(0.8, 1.4, args.nomega)[None, :]
    rk.simulate(dict(FIG7, F=F[:2], Omega=Omega[:, :2]), dict(options, periods=2, transient_periods=1, samples=1))

    times: dict = {"direct": [], "pair": [], 1: [], 2: []}
    same = True
    info = {}
    # DESIGN CHOICE: one server at a time: an idle cluster's heartbeats and memory monitors
    # take CPU from the one being measured (2 cores here)
    for _ in range(args.repeat):
        t, direct = run_direct(F, Omega, options)
        times["direct"].append(t)
        times["pair"].append(run_direct_pair(F, Omega, options))
        for workers in (1, 2):
            with Server(workers) as srv:
                with httpx.Client(base_url=srv.url, timeout=30) as c:  # warm the kernels (numba disk cache)
                    wait(c, submit(c, "lyapunov", {"params": FIG7, "axes": {"F": {"start": 0, "stop": 1, "num": 4}},
                                                   "options": {"transient_periods": 1, "periods": 2}}))
                t, info[workers], ds = run_service(srv, inputs)
            times[workers].append(t)
            for name in ("lle", "lle2", "regime", "period", "escape_time", "resolved"):
                same &= np.array_equal(ds[name].values, direct[name], equal_nan=True)
    best = {k: min(v) for k, v in times.items()}
    # each round's own ratios (its four runs a minute apart), then their median: a slow spell of
    # this shared machine moves a round's times together more than it moves their ratios
    rounds = [{"speedup": times[1][i] / times[2][i], "ceiling": times["direct"][i] / times["pair"][i],
               "overhead": times[1][i] / times["direct"][i] - 1} for i in range(args.repeat)]
    print(json.dumps({
        "grid": [args.nf, args.nomega], "points": args.nf * args.nomega, "periods": 2 * args.periods,
        "tasks": info[1]["chunks"], "repeat": args.repeat,
        "direct_s": round(best["direct"], 2), "service_1_worker_s": round(best[1], 2),
        "service_2_workers_s": round(best[2], 2),
        "speedup_2_over_1": round(best[1] / best[2], 3),
        "direct_two_processes_s": round(best["pair"], 2),
        "machine_ceiling_2_over_1": round(best["direct"] / best["pair"], 3),
        "overhead_1_worker_vs_direct": round(best[1] / best["direct"] - 1, 3),
        "median_of_rounds": {k: round(float(np.median([r[k] for r in rounds])), 3) for k in rounds[0]},
        "times_s": {str(k): [round(x, 2) for x in v] for k, v in times.items()},
        "result_equals_direct": bool(same),
    }))

if __name__ == "__main__":
    main()
