"""Smoke check of a running rayduff service: one small job of every kind it lists, to successful.

    python3 .ci/smoke.py http://127.0.0.1:PORT [--pid PID] [--timeout SECONDS]

Waits for ``GET /health`` to answer 200 (failing at once if process PID, the server, exits),
takes the kinds from ``GET /processes`` (so a kind added later is never missed), submits the
small example request below for each, waits until every job is ``successful``, and opens each
result over HTTP with xarray, as the README does. A kind with no example here fails the check:
add one. Uses only the package's runtime dependencies (httpx, xarray), because .ci/run runs it in
an environment holding nothing but what the README's install command installed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import httpx
import xarray as xr

_SIM = {"transient_periods": 20, "periods": 30, "warmup_periods": 5}
#: the double-well set (gamma = -1) of the paper's Fig. 1 parameters
_WELL = {"gamma": -1.0, "alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.5, "eps": 1.0, "lambda": 1.0,
         "Omega": 1.0}

#: kind -> a small execution request's inputs (a few points, short runs, more than one chunk)
EXAMPLES: dict[str, dict] = {
    "lyapunov": {"axes": {"F": {"start": 0.0, "stop": 2.0, "num": 4}}, "options": {**_SIM, "chunk_points": 2}},
    "bifurcation": {"params": {"Omega": 1.0}, "axes": {"F": {"start": 0.2, "stop": 3.0, "num": 4}},
                    "options": {**_SIM, "samples": 5, "chunk_points": 2}},
    "basin": {"params": {"F": 0.8}, "axes": {"x0": {"start": -1.0, "stop": 1.0, "num": 2},
                                             "v0": {"start": -1.0, "stop": 1.0, "num": 2}},
              "options": {**_SIM, "chunk_points": 2}},
    "amplitude": {"params": {"F": 0.5}, "axes": {"Omega": {"start": 0.8, "stop": 1.2, "num": 3}},
                  "options": {"hb_steps_per_period": 64, "sweep_transient_periods": 20,
                              "sweep_average_periods": 10, "chunk_points": 2}},
    "trajectory": {"params": {"Omega": 1.1}, "axes": {"F": {"values": [0.3, 1.0]}},
                   "options": {"transient_periods": 10, "periods": 3, "points_per_period": 8, "chunk_points": 1}},
    # the right-hand well's period-1 orbit of the double-well oscillator, followed a short way in F
    "continuation": {"params": _WELL, "parameter": "F", "range": [0.0, 0.2],
                     "seeds": [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0}],
                     "options": {"max_points": 6, "check": "none"}},
    # its fold followed in (F, Omega) for a few points from the fold the one-parameter run finds
    "bifurcation_curve": {"params": _WELL, "parameter": "F", "range": [0.0, 2.0], "bifurcation": "fold",
                          "second_parameter": "Omega", "second_range": [0.95, 1.05],
                          "seeds": [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0}],
                          "options": {"max_points": 6, "check": "none"}},
    # attractors reached from a 3 x 3 grid of initial conditions, followed over three values of F
    "attractors": {"params": _WELL, "axes": {"F": {"start": 0.1, "stop": 0.3, "num": 3}},
                   "options": {"ic_x0_num": 3, "ic_v0_num": 3, "chunk_points": 2}},
}
TERMINAL = ("successful", "failed", "dismissed")


def fail(msg: str) -> None:
    print(f"smoke: FAILED: {msg}", file=sys.stderr, flush=True)
    raise SystemExit(1)


def wait_health(client: httpx.Client, pid: int | None, timeout: float) -> dict:
    deadline, last = time.monotonic() + timeout, None
    while time.monotonic() < deadline:
        if pid is not None:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                fail(f"the server (pid {pid}) exited before /health answered (last: {last})")
        try:
            r = client.get("/health", timeout=5)
            if r.status_code == 200:
                return r.json()
            last = f"HTTP {r.status_code}: {r.text[:200]}"
        except httpx.HTTPError as exc:
            last = repr(exc)
        time.sleep(0.5)
    fail(f"/health did not answer 200 within {timeout:.0f} s (last: {last})")


def expected_sizes(inputs: dict) -> dict[str, int]:
    """Each scanned axis and how many values it has, as the result's coordinate must hold them."""
    return {name: (len(a["values"]) if "values" in a else a["num"]) for name, a in inputs.get("axes", {}).items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("url")
    ap.add_argument("--pid", type=int, help="the server's process id: fail at once if it exits")
    ap.add_argument("--timeout", type=float, default=300, help="seconds for start-up, and again for the jobs")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    with httpx.Client(base_url=args.url.rstrip("/"), timeout=60) as client:
        health = wait_health(client, args.pid, args.timeout)
        print(f"smoke: /health ok after {time.monotonic() - t0:.1f} s ({health['workers']} workers)", flush=True)
        r = client.get("/processes")
        if r.status_code != 200:
            fail(f"GET /processes answered {r.status_code}: {r.text[:300]}")
        kinds = [p["id"] for p in r.json()["processes"]]
        if not kinds:
            fail("GET /processes lists no kind")
        missing = [k for k in kinds if k not in EXAMPLES]
        if missing:
            fail(f"no example request for kind(s) {', '.join(missing)}: add one to EXAMPLES in .ci/smoke.py")
        jobs = {}
        for kind in kinds:
            r = client.post(f"/processes/{kind}/execution", json={"inputs": EXAMPLES[kind]})
            if r.status_code != 201:
                fail(f"{kind}: POST /processes/{kind}/execution answered {r.status_code}: {r.text[:500]}")
            jobs[kind] = r.json()["jobID"]
        t1 = time.monotonic()
        for kind, job_id in jobs.items():
            info: dict = {}
            while time.monotonic() - t1 < args.timeout:
                info = client.get(f"/jobs/{job_id}", params={"wait": 30}, timeout=45).json()
                if info.get("status") in TERMINAL:
                    break
            if info.get("status") != "successful":
                fail(f"{kind}: job {job_id} is {info.get('status')!r}, not successful: {info.get('message')}")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ds = xr.open_zarr(f"{args.url.rstrip('/')}/jobs/{job_id}/zarr").load()
            sizes = {name: ds[name].size for name in expected_sizes(EXAMPLES[kind]) if name in ds.coords}
            if ds.attrs.get("kind") != kind or sizes != expected_sizes(EXAMPLES[kind]) or not ds.data_vars:
                fail(f"{kind}: job {job_id}'s dataset does not match its request: kind={ds.attrs.get('kind')!r}, "
                     f"axes {sizes} (requested {expected_sizes(EXAMPLES[kind])}), {len(ds.data_vars)} variables")
            print(f"smoke: {kind}: job {job_id} successful at {time.monotonic() - t0:.1f} s, "
                  f"{len(ds.data_vars)} variables over {dict(ds.sizes)}", flush=True)
    print(f"smoke: {len(kinds)} kinds ({', '.join(kinds)}) successful in {time.monotonic() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
