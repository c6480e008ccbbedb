"""Refined maps against full grids, through the service: what refinement saves, and what it gets wrong.

Two maps (issue 17 must-show 3), each run twice on one server (2 workers) in one run: the full
grid, then the same request with ``refine: true`` (both computed: benchmarks/_harness.py asks
for ``fresh`` and raises if a job was served from the result cache):

* ``lyapunov``: exponents over (F, Omega) at the paper's Fig. 7 set (eps = 1, mu = 1e-4,
  beta = k1 = k2 = 0.05, gamma = 1, alpha = 0.3, lambda = 1) from (x0, v0) = (0, 0), F in
  [0, 3], Omega in [0.5, 2] (a smooth map: an escaped region and a quasiperiodic one split by
  straight-ish boundaries, a few chaotic and escaping specks);
* ``basin``: the Fig. 15 basin (the Fig. 9 set: beta = k1 = k2 = 0.5, Omega = 3, F = 10) over
  x0, v0 in [-2, 2] (fractal boundaries: refinement is not expected to save much).

For each it reports the trajectories computed, as a fraction of the full grid (the store's
``refine_computed_fraction``); the wall time of each job (POST to successful, to a status request
the server holds until the job ends) and their ratio, measured side by side; when the first
level's map was ready (the job's status reports level 1); the share of the inferred points
whose label (``regime``) differs from the full grid's, over all of them and over a random sample
of ``--sample`` inferred points recomputed directly with ``rayduff_kernels.simulate`` in this
process (which also checks, bit for bit, that the full grid's values at those points are the
kernels'); and that every computed point of the refined map equals the full grid's. Targets
(issue 17) for the smooth map: at most 25 % of the trajectories and at most 0.5 % wrong inferred
labels; the fractal basin's figures are reported as they are.

    python benchmarks/refine.py [--maps lyapunov basin] [--n 1024] [--basin-n 512]
        [--periods 300] [--basin-periods 300] [--sample 2000] [--output out.json] [--save DIR]

``--periods`` sets both the transient and the recorded periods (the service's default is 300
each). The sizes are arguments because the issue's 512 x 512 basin takes hours on a shared
2-core machine; the run's own sizes are printed with the figures.

Measured on this project's shared 2-core machine (2 workers, niced, default options):

* ``--maps lyapunov --n 1024`` at commit eceedab (per-step accuracy control, the centre check;
  the machine loaded by other work): 12.9 % of the trajectories computed (16641 / 22126 / 25854 /
  70140 by level), 369 of the 913815 inferred labels wrong (0.040 %; 2 of a 2000-point direct
  sample), every computed point equal to the full grid's; full grid 2433 s, refined 858 s (ratio
  0.35). The figures below are from before per-step control and the check.

* ``--maps lyapunov --n 1024`` (the issue's size; 300 + 300 periods): 6.39 % of the trajectories
  computed (16641 / 5903 / 13185 / 31282 by level); full grid 566 s, refined 103 s (ratio 0.18),
  the coarse map ready at 27 s, the levels at 27 / 48 / 71 / 103 s; 353 of 981565 inferred labels
  wrong (0.036 %), 2 of a sample of 2000 recomputed directly (0.1 %); every computed point equal
  to the full grid's, the full grid equal to the kernels at the sample. At 512 x 512: 9.7 %
  computed, ratio 0.46 (146 s against 67 s, in an earlier run with the machine's load average
  near 5 from other work, against 1.5-2.4 at the end of the 1024 run); at 256 x 256: 16.2 %. The coarse level is 1/64 of the grid (1.6 %) at any
  size; the rest grew 1.8x per doubling of the side (14.5, 8.1, 4.8 % of the grid), about like
  the boundaries' length plus the isolated specks (139 of 262144 points chaotic at 512 x 512).
* ``--maps basin --basin-n 256 --basin-periods 300``: 97.7 % computed (1089 / 3120 / 12226 /
  47570 by level: about 4x per halving, an area-filling boundary at these scales), full grid 478 s,
  refined 498 s (ratio 1.04), 92 of the 1531 inferred labels wrong (6.0 %; all of them were the
  sample; measured before refined basins got attractor ids and per-step accuracy control).
* ``--maps basin --basin-n 512 --sample 2000`` (commit 5c99249: attractor ids, cycle keys,
  twins, per-step control): 94.4 % computed (4225 / 12202 / 47340 / 183686 by level), full grid
  417 s, refined 345 s (ratio 0.83; the full grid shared the machine with a CI run for most of
  its time, so the ratio is rough), levels ready at 11, 40, 118, 345 s; computed points equal the
  full grid's; 1563 of the 14691 inferred labels wrong (10.6 %; 206 of a 2000-point direct
  sample, 10.3 %), the same points' attractor ids (one attractor found in both); full grid
  regimes escaped 88967, periodic 173155, unsettled 22.
* ``--maps basin --basin-n 512 --save DIR`` (commit f099a40: cells of at most 2 steps inferred over
  x0, v0, the twins' verdict deciding, the centre check): 98.7 % computed (4225 / 12416 / 49408 /
  192748 by level), 6 of the 3347 inferred labels wrong (0.18 %; 2 of a 2000-point direct sample),
  computed points equal to the full grid's; full grid 768 s, refined 897 s (ratio 1.17, the machine
  loaded by other work throughout). The same run at the commit before (cells of up to 8 steps,
  the centre check): 95.8 % computed, 956 of 10959 inferred labels wrong (8.7 %).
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

from _harness import Server, check_computed, submit

FIG7 = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0}
FIG15 = {**FIG7, "beta": 0.5, "k1": 0.5, "k2": 0.5, "Omega": 3.0, "F": 10.0}
VARIABLES = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")


def requests(args) -> dict[str, tuple[str, dict]]:
    """Map name → (kind, inputs) of the full-grid request."""
    return {
        "lyapunov": ("lyapunov", {
            "params": {**FIG7, "x0": 0.0, "v0": 0.0},
            "axes": {"F": {"start": 0.0, "stop": 3.0, "num": args.n}, "Omega": {"start": 0.5, "stop": 2.0, "num": args.n}},
            "options": {"transient_periods": args.periods, "periods": args.periods}}),
        "basin": ("basin", {
            "params": dict(FIG15),
            "axes": {"x0": {"start": -2.0, "stop": 2.0, "num": args.basin_n},
                     "v0": {"start": -2.0, "stop": 2.0, "num": args.basin_n}},
            "options": {"transient_periods": args.basin_periods, "periods": args.basin_periods}}),
    }


def run_job(srv: Server, kind: str, inputs: dict, timeout: float) -> dict:
    """Submit, follow the job's levels, wait for its end; its wall times and dataset."""
    import xarray as xr

    with httpx.Client(base_url=srv.url, timeout=60) as c:
        t0 = time.perf_counter()
        job = submit(c, kind, inputs)
        levels: dict[int, float] = {}
        deadline = time.monotonic() + timeout
        while True:
            # held by the server until the job ends or 1 s passed: levels are seen within ~1 s
            info = c.get(f"/jobs/{job}", params={"wait": 1}).json()
            if info.get("level"):
                levels.setdefault(int(info["level"]), time.perf_counter() - t0)
            if info["status"] in ("successful", "failed", "dismissed"):
                break
            if time.monotonic() > deadline:
                raise TimeoutError(job)
        elapsed = time.perf_counter() - t0
        assert info["status"] == "successful", info
        check_computed(info)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(f"{srv.url}/jobs/{job}/zarr").load()
    return {"job": job, "seconds": elapsed, "levels_at": levels, "tasks": info["chunks"], "ds": ds}


def compare(name: str, kind: str, inputs: dict, full: dict, refined: dict, sample: int, seed: int) -> dict:
    """The figures of one map: fractions, times, wrong inferred labels."""
    a, b = full["ds"], refined["ds"]
    flags = b["computed"].values
    computed, inferred = flags == 1, flags == 0
    assert not np.isnan(flags).any(), "a finished refined map has no unknown point"
    same_computed = all(np.array_equal(b[v].values[computed], a[v].values[computed], equal_nan=True)
                        for v in VARIABLES)
    wrong_all = b["regime"].values[inferred] != a["regime"].values[inferred]
    # a random sample of inferred points, recomputed directly
    rng = np.random.default_rng(seed)
    where = np.flatnonzero(inferred.ravel())
    pick = rng.choice(where, size=min(sample, where.size), replace=False) if where.size else where
    dims = list(b["regime"].dims)
    ia, ib = np.unravel_index(pick, flags.shape)
    params = {**inputs["params"], dims[0]: b[dims[0]].values[ia], dims[1]: b[dims[1]].values[ib]}
    from worker.spec import ScanSpec

    options = ScanSpec.parse(kind, inputs).scan_options  # what the service's kernels ran with
    t0 = time.perf_counter()
    direct = rk.simulate(params, options, tangents=2) if pick.size else {"regime": np.zeros(0), "lle": np.zeros(0)}
    direct_s = time.perf_counter() - t0
    sample_regime = b["regime"].values.ravel()[pick]
    full_matches_direct = bool(np.array_equal(a["regime"].values.ravel()[pick], direct["regime"])
                               and np.array_equal(a["lle"].values.ravel()[pick], direct["lle"], equal_nan=True))
    lle_err = np.abs(b["lle"].values[inferred] - a["lle"].values[inferred])
    classes = {int(k): int(v) for k, v in zip(*np.unique(a["regime"].values, return_counts=True))}
    return {
        "map": name, "kind": kind, "shape": list(flags.shape), "periods": inputs["options"]["transient_periods"],
        "full_regimes": classes,
        "computed_fraction": float(b.attrs["refine_computed_fraction"]),
        "computed_by_level": json.loads(b.attrs["refine_computed_by_level"]),
        "tasks_full": full["tasks"], "tasks_refined": refined["tasks"],
        "seconds_full": round(full["seconds"], 2), "seconds_refined": round(refined["seconds"], 2),
        "wall_ratio": round(refined["seconds"] / full["seconds"], 4),
        "level_ready_seconds": {k: round(v, 2) for k, v in sorted(refined["levels_at"].items())},
        "computed_equal_full_grid": same_computed,
        "inferred_points": int(inferred.sum()),
        "wrong_inferred_all": int(wrong_all.sum()),
        "wrong_inferred_fraction_all": float(wrong_all.mean()) if wrong_all.size else 0.0,
        "sample": int(pick.size),
        "wrong_inferred_sample": int(np.sum(sample_regime != direct["regime"])),
        "wrong_inferred_fraction_sample": float(np.mean(sample_regime != direct["regime"])) if pick.size else 0.0,
        "full_grid_equals_direct_at_sample": full_matches_direct,
        "sample_direct_seconds": round(direct_s, 2),
        "inferred_lle_abs_error": {"median": float(np.nanmedian(lle_err)) if np.isfinite(lle_err).any() else None,
                                   "p99": float(np.nanpercentile(lle_err, 99)) if np.isfinite(lle_err).any() else None,
                                   "max": float(np.nanmax(lle_err)) if np.isfinite(lle_err).any() else None},
        **attractor_figures(a, b, inferred),
    }


def attractor_figures(full, refined, inferred) -> dict:
    """A basin's inferred attractor ids against the full grid's (none for maps without ids)."""
    if "attractor" not in full or "attractor" not in refined:
        return {}
    wrong = refined["attractor"].values[inferred] != full["attractor"].values[inferred]
    return {"attractors_found": [int(full["attractors_found"]), int(refined["attractors_found"])],
            "wrong_inferred_attractor_all": int(wrong.sum()),
            "wrong_inferred_attractor_fraction_all": float(wrong.mean()) if wrong.size else 0.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--maps", nargs="+", default=["lyapunov", "basin"], choices=["lyapunov", "basin"])
    ap.add_argument("--n", type=int, default=1024, help="points a side of the Lyapunov map")
    ap.add_argument("--basin-n", type=int, default=512, help="points a side of the basin")
    ap.add_argument("--periods", type=int, default=300, help="the Lyapunov map's transient and recorded periods")
    ap.add_argument("--basin-periods", type=int, default=300, help="the basin's transient and recorded periods")
    ap.add_argument("--levels", type=int, default=4, help="refine_levels")
    ap.add_argument("--sample", type=int, default=2000, help="inferred points recomputed directly")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--timeout", type=float, default=4 * 3600)
    ap.add_argument("--output", type=Path)
    ap.add_argument("--save", type=Path, help="a folder to keep each map's full and refined datasets in (zarr)")
    args = ap.parse_args()
    reqs = requests(args)
    results = []
    biggest = max([args.n ** 2 if "lyapunov" in args.maps else 0, args.basin_n ** 2 if "basin" in args.maps else 0])
    with Server(args.workers, ["--max-points", str(max(1_000_000, biggest))]) as srv:
        warm = {"params": {"x0": 0.5}, "axes": {"F": {"values": [0.5, 1.0]}},
                "options": {"transient_periods": 2, "periods": 2}}
        run_job(srv, "lyapunov", warm, 600)  # the workers' kernels loaded before timing
        for name in args.maps:
            kind, inputs = reqs[name]
            refined_inputs = {**inputs, "options": {**inputs["options"], "refine": True, "refine_levels": args.levels}}
            full = run_job(srv, kind, inputs, args.timeout)
            refined = run_job(srv, kind, refined_inputs, args.timeout)
            out = compare(name, kind, refined_inputs, full, refined, args.sample, args.seed)
            if args.save:  # for a look at where the inferred labels went wrong
                for which, job in (("full", full), ("refined", refined)):
                    job["ds"].to_zarr(args.save / f"{name}_{which}.zarr", mode="w")
            print(json.dumps(out), flush=True)
            results.append(out)
    if args.output:
        args.output.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
