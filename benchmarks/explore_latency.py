"""A click's orbit through the service: POST with ``Prefer: wait`` to results in hand, then its data.

Issue 22's target: a click's orbit (300 periods) drawn within 1.5 s of the click. This measures
the server's part, on a warm service this script starts (loopback, ``--workers`` workers, kernels
compiled before anything is timed, benchmarks/_harness.py):

* ``answer``: from the POST of a one-point ``trajectory`` job (``periods`` recorded after the
  service's default transient of 300, ``fresh`` set so it is computed every time, a different
  initial condition each round, as clicks on different pixels; at the paper's Fig. 7 parameters
  with F = 0.05, where these orbits stay bounded: at the defaults they escape and stop early) with ``Prefer: wait=<--wait>``
  to its synchronous answer in hand (200, the results document, ``Preference-Applied: wait``);
* ``netcdf``: one GET of the results' NetCDF link, read into x(t), v(t) arrays (h5netcdf);
* ``zarr``: the same arrays read with ``xarray.open_zarr`` from the results' zarr link (its
  consolidated metadata and one chunk of each array, as a browser zarr reader would);

each ``--repeat`` times; it prints JSON: median and max of each, and how many answers were
synchronous (every one should be). After each round (not timed) the job's statusInfo is checked
to be computed, not served from the result cache (``wait``).

    PYTHONPATH=. python benchmarks/explore_latency.py [--repeat 10] [--periods 300] [--workers 2]

Measured on this project's shared 2-core machine (other engineers' tests running beside it;
2 workers, niced), three runs of 10: answer median 0.59 / 0.76 / 0.98 s, max 4.16 / 4.13 /
3.04 s; NetCDF fetch (482 kB, 19200 samples per array) median 0.25-0.52 s, max 0.56-0.92 s;
zarr fetch of x and v median 0.06-0.11 s, max 0.07-0.16 s. In the third run (the only one
that printed every round) the max was the first timed round: 3.04 s, then 0.74-1.33 s. The
cause, since checked: not the kernel (each worker's warm-up compiles the dense trajectory, and the
first task's compute took 0.1 s like the others) but the first task's import of worker.tasks on
each worker (0.6-0.9 s measured), which worker/warmup.py now does as its last stage. Measured
after that, on a fresh warm service, six of this request in a row (an ad-hoc script, no untimed
round, before and after the change): the first answer 0.38 s,
the second worker's first 0.24 s, the rest 0.21-0.27 s (before: 2.1-2.3 s, then 0.93-0.97 s).
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import xarray as xr

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed copy

from _harness import Server, submit_sync, wait  # noqa: E402


#: The paper's Fig. 7 set at a weak forcing: bounded orbits (every one is checked finite)
BOUNDED = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
           "F": 0.05}


def link(doc: dict, output: str) -> str:
    return doc[output]["href"]


def round_trip(c: httpx.Client, periods: int, x0: float, wait_s: int) -> dict:
    """One click: the answer's time, then each way of fetching x and v (seconds)."""
    inputs = {"params": {**BOUNDED, "x0": x0, "v0": 0.0}, "options": {"periods": periods}}
    t0 = time.perf_counter()
    job, answer = submit_sync(c, "trajectory", inputs, wait_s)
    t_answer = time.perf_counter() - t0
    sync = answer.status_code == 200 and answer.headers.get("preference-applied", "").startswith("wait=")
    out = {"answer": t_answer, "sync": sync}
    if sync:
        doc = answer.json()
        t0 = time.perf_counter()
        nc = c.get(link(doc, "netcdf"))
        nc.raise_for_status()
        with xr.open_dataset(io.BytesIO(nc.content), engine="h5netcdf") as ds:
            x, v = np.asarray(ds["x"].values), np.asarray(ds["v"].values)
        out["netcdf"] = time.perf_counter() - t0
        out["netcdf_bytes"] = len(nc.content)
        t0 = time.perf_counter()
        with xr.open_zarr(link(doc, "zarr"), consolidated=True) as ds:
            zx, zv = np.asarray(ds["x"].values), np.asarray(ds["v"].values)
        out["zarr"] = time.perf_counter() - t0
        if not (np.array_equal(x, zx, equal_nan=True) and np.array_equal(v, zv, equal_nan=True)):
            raise AssertionError(f"job {job}: the NetCDF and zarr arrays differ")
        out["samples"] = int(x.size)
        if not np.isfinite(x).all():
            raise AssertionError(f"job {job}: the orbit escaped; the benchmark times bounded orbits")
    wait(c, job)  # computed, not served (the harness raises otherwise)
    return out


def summary(values: list[float]) -> dict:
    return {"median_s": round(statistics.median(values), 4), "max_s": round(max(values), 4), "n": len(values)}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--periods", type=int, default=300)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--wait", type=int, default=10, help="seconds of Prefer: wait")
    args = ap.parse_args(argv)
    rounds = []
    with Server(args.workers) as srv, httpx.Client(base_url=srv.url, timeout=60) as c:
        round_trip(c, args.periods, 0.123, args.wait)  # a first request through every route, untimed
        for i in range(args.repeat):
            rounds.append(round_trip(c, args.periods, 0.25 + 0.01 * i, args.wait))
    done = [r for r in rounds if r["sync"]]
    result = {
        "kind": "trajectory", "points": 1, "periods": args.periods, "transient_periods": 300,
        "workers": args.workers, "prefer_wait_s": args.wait,
        "synchronous_answers": len(done), "rounds": len(rounds),
        "answer": summary([r["answer"] for r in rounds]),
        "answers_s": [round(r["answer"], 4) for r in rounds],
        "fetch_netcdf": summary([r["netcdf"] for r in done]) if done else None,
        "fetch_zarr": summary([r["zarr"] for r in done]) if done else None,
        "netcdf_bytes": done[0]["netcdf_bytes"] if done else None,
        "samples_per_array": done[0]["samples"] if done else None,
        "answer_plus_netcdf_max_s": round(max(r["answer"] + r["netcdf"] for r in done), 4) if done else None,
        "target_s": 1.5,
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
