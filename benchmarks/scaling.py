"""The same Lyapunov map through the service with 1 and with 2 workers, and the kernels called
directly in one process on the same grid.

Reports the wall time of each (service: from the POST until the job reports successful),
the speed-up from 1 to 2 workers (target >= 1.8) and the service's overhead against the
direct kernel call (target <= 10 %). Loopback only; the workers' kernels are loaded from the
numba disk cache before timing (a warm-up job), so compile time is not counted.

    python benchmarks/scaling.py [--nf 48 --nomega 24 --periods 200]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed copy

import rayduff_kernels as rk

from _harness import Server, submit, wait

FIG7 = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
        "x0": 0.5, "v0": 0.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nf", type=int, default=48)
    ap.add_argument("--nomega", type=int, default=24)
    ap.add_argument("--periods", type=int, default=200)
    args = ap.parse_args()
    axes = {"F": {"start": 0.0, "stop": 3.0, "num": args.nf}, "Omega": {"start": 0.8, "stop": 1.4, "num": args.nomega}}
    options = {"transient_periods": args.periods, "periods": args.periods}
    inputs = {"params": FIG7, "axes": axes, "options": options}

    F = np.linspace(0.0, 3.0, args.nf)[:, None]
    Omega = np.linspace(0.8, 1.4, args.nomega)[None, :]
    rk.simulate(dict(FIG7, F=F[:2], Omega=Omega[:, :2]), dict(options, periods=2, transient_periods=1, samples=1))  # warm
    t0 = time.perf_counter()
    direct = rk.simulate(dict(FIG7, F=F, Omega=Omega), dict(options, samples=1))
    t_direct = time.perf_counter() - t0

    times = {}
    for workers in (1, 2):
        with Server(workers) as srv, httpx.Client(base_url=srv.url, timeout=30) as c:
            warm = submit(c, "lyapunov", {"params": FIG7, "axes": {"F": {"start": 0, "stop": 1, "num": 4}},
                                          "options": {"transient_periods": 1, "periods": 2}})
            wait(c, warm)
            t0 = time.perf_counter()
            job = submit(c, "lyapunov", inputs)
            info = wait(c, job)
            times[workers] = time.perf_counter() - t0
            assert info["status"] == "successful", info
            import xarray as xr
            ds = xr.open_zarr(f"{srv.url}/jobs/{job}/zarr")
            same = np.array_equal(ds["lle"].values, direct["lle"], equal_nan=True)
    print(json.dumps({
        "grid": [args.nf, args.nomega], "points": args.nf * args.nomega, "periods": 2 * args.periods,
        "direct_s": round(t_direct, 2), "service_1_worker_s": round(times[1], 2),
        "service_2_workers_s": round(times[2], 2),
        "speedup_2_over_1": round(times[1] / times[2], 3),
        "overhead_1_worker_vs_direct": round(times[1] / t_direct - 1, 3),
        "result_equals_direct": bool(same),
    }))


if __name__ == "__main__":
    main()
