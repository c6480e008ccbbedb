"""The same Lyapunov map through the service with 1 and with 2 workers, and the kernels called
directly in one process and in two, on the same grid.

The map: exponents over F x Omega at the paper's Fig. 7 parameters from (x0, v0) = (0.5, 0),
with the service's default options (300 transient + 300 recorded periods, max_step 0.02, the
half-step check on a 10 % sample): 128 x 48 = 6144 trajectories, ~2e5 RK4 steps each where
they stay bounded. Options are the same for all runs, so the results must be equal bit for bit
(checked and reported).

Every service job is computed: the rounds of ``--repeat`` submit the same request again, which
the service's result cache would answer at once from the first round's stored result (its job
created ``successful``, ``servedFrom`` naming the first, nothing computed). benchmarks/_harness.py
asks for ``fresh`` on every job and raises if one was served from the cache all the same (checked
at its creation and at its end). Runs before that harness timed cache look-ups from the second
round on: ``--repeat 3`` reported an overhead of -99.5 % and a speed-up of 1.06; those figures
measured nothing and are void.

Reports the wall time of each run (service: from the POST until the job reports successful, to
a status request the server holds until the job ends, ``GET /jobs/{id}?wait=``; direct: the
kernel call), with the service's default chunking, and three ratios:

* ``speedup_2_over_1``: the service with 1 worker over the service with 2 (the issue's target is
  1.8);
* ``machine_ceiling_2_over_1``: the same map run directly in one process over its two halves
  (alternate F values) run directly in two warm processes at once, the slower half's time: the
  speed-up two busy cores give the bare kernels on this machine at that time, the ceiling the
  service's 2 workers are measured against (on the shared 2-vCPU machine these figures come
  from it was 1.59, below the 1.8 target: a core there runs slower while its neighbour is busy);
  ``speedup_of_ceiling`` is the first over the second (1: the service's two workers scale as
  well as two bare processes do; the service balances its chunks as they finish where the pair
  splits the grid once, so it can come out slightly above 1);
* ``overhead_1_worker_vs_direct``: the service with 1 worker over the direct call in one process,
  minus 1 (target <= 10 %): the same computation (the same options, the half-step check
  included, the results compared bit for bit) on one core each, so what is left is the
  service's own cost (planning, the queue, the store, the check's separate tasks).

Loopback only; the kernels are loaded from the numba disk cache before timing (a warm-up job on
each server, a warm-up call in each process), so compile time is not counted. Both servers are
up for the whole run and the runs of a round follow each other at once, in the order pair,
direct, 1 worker, 2 workers (reversed every other round), so each ratio compares neighbours; the idle server's CPU during each service run is reported (``idle_server_cores``:
the most, in cores). With ``--repeat`` each run is repeated and the best time kept; since this
shared machine's speed drifts, the median over rounds of each round's own ratios is reported
too, with every time.
On Linux it also reports the hypervisor's steal share during each kind of run (``steal`` of
``psutil.cpu_times``: time the host gave other guests while this machine's CPUs wanted to run): on a
shared virtual machine, part of what two busy cores can lose and one does not. It is only part:
on the 2-vCPU machine these figures came from, steal was 6-8 % of CPU time with both cores busy
(about 1 % with one) in one series of rounds, and 0.1-0.2 % in another whose two processes
still gave only 1.59x (a core's speed there also drops when its neighbour is busy, which no
counter in the guest shows).

    python benchmarks/scaling.py [--nf 128 --nomega 48 --periods 300 --repeat 1]

Issue 20, ``--repeat 3`` at d790b27 (a chunk's kernel calls one per step count, 3b5fd73; the runs
without the error estimate, cf03df3), twice back to back, the machine otherwise idle (load
average about 1): best of rounds / median of rounds. Run 1: speed-up 1.718 / 1.718, ceiling
1.672 / 1.785, of the ceiling 1.028 / 0.961, overhead 9.9 % / 9.9 % (direct 7.62 s, 1 worker
8.38 s, 2 workers 4.88 s, pair 4.56 s). Run 2: speed-up 1.809 / 1.696, ceiling 1.662 / 1.662, of
the ceiling 1.089 / 1.021, overhead 15.7 % / 11.2 % (7.12, 8.23, 4.55, 4.28 s). The issue's
targets (of the ceiling >= 0.97 as the median of 3 rounds, overhead <= 10 %) each held in one of
the two runs. Results bit-identical to the direct call in every round. What is left of the
overhead is mostly the kernels' own: each call of the adaptive runner ends in a drain (its last
long transients stepped in a part-empty lane set), so 8 chunks do 1.16x the lane work of the
whole grid in one call (the runner's work counters).

After the narrowed step widths (the drain steps at fewer lanes and checks only those) and check
tasks of up to a chunk's points (c34cba2: 4 check tasks, not 5 of at most 192 points),
``--repeat 3``, best / median of rounds. With widths 64, 32, 16, 8, 4 (9452aa6; the kernels of
the 8 chunks then take 1.02-1.06x the whole grid's, was 1.13-1.15x), twice back to back: run 1
speed-up 1.866 / 1.866, ceiling 1.894 / 1.894, of the ceiling 0.921 / 0.944, overhead 6.1 % /
6.1 % (direct 6.25 s, 1 worker 6.64 s, 2 workers 3.81 s, pair 3.30 s); run 2 speed-up 1.790 /
1.750, ceiling 1.368 / 1.359 (the pair slow: 4.47-5.09 s), of the ceiling 1.308 / 1.279,
overhead 13.6 % / 11.6 % (6.12, 6.95, 3.89, 4.47 s). With widths 64, 16, 4 (8ad79d3, kept:
10 s less of a fresh compile; chunks 1.09-1.11x the whole grid's kernels): speed-up 1.817 /
1.819, ceiling 1.782 / 1.728, of the ceiling 1.020 / 1.073, overhead 12.0 % / 12.2 % (6.05,
6.78, 3.73, 3.40 s). The ceiling target held, the overhead target not; the direct call itself
is 16-20 % faster than before (7.1-7.6 s), the service's absolute overhead 0.4-0.8 s.

At b2bd1e3 (step loops without register spills, a narrowed set's runs long, the numba cache
keyed by the kernels' sources), ``--repeat 3``: speed-up 1.787 / 1.784, ceiling 1.825 /
1.829, of the ceiling 0.979 / 0.975, overhead 13.5 % / 13.5 % (direct 5.47 s, 1 worker 6.21 s,
2 workers 3.47 s, pair 3.00 s). The ceiling target holds, the overhead target not. Two runs
before b2bd1e3 read overhead 17-21 %, direct 6.0 s: the service's workers and the direct call
loaded the previous session's runners from the cache beside the sources (numba did not see
that period_runner.py had changed), so they are void. The same 12 tasks run in one process
(/tmp driver, empty cache): direct 5.44 s, tasks 6.06-6.16 s plus the template 0.08-0.17 s;
of the tasks, the 8 chunks 5.0 s against about 4.5 s for the grid in one call (each chunk's
step-count groups drain: 11 groups against 4), the 4 check tasks 1.07 s against about 0.9 s.

At a4390d3, a faster machine (AMD EPYC Zen 5), ``--repeat 3``, best / median of rounds:
speed-up 1.727 / 1.695, ceiling 1.791 / 1.548, of the ceiling 0.964 / 1.147, overhead 18.8 % /
18.4 % (direct 3.70 s, 1 worker 4.39 s, 2 workers 2.55 s, pair 2.07 s); results equal to the
direct call. The ceiling target holds as the median; the overhead target not: the service's
absolute overhead (0.7 s) stayed while the direct call fell from 5.47 s (b2bd1e3, the
slower machine) to 3.70 s.

At 63403cd (the kernels of a4390d3), the same machine, ``--repeat 3``: speed-up 1.726 / 1.689,
ceiling 1.677 / 1.682, of the ceiling 1.030 / 1.020, overhead 12.5 % / 17.2 % (direct 3.47 s, 1
worker 3.91 s, 2 workers 2.26 s, pair 2.07 s). benchmarks/task_overhead.py takes the overhead
apart in one process: the chunks' kernels alone are 1.09-1.11x the whole grid's there (their
drains), most of the 10 % the target allows.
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
    t0 = time.perf_counter()
    rk.simulate(dict(FIG7, F=F, Omega=Omega), dict(options, samples=1))
    return time.perf_counter() - t0


def _warm(_) -> None:
    rk.simulate(dict(FIG7, F=np.zeros((2, 1)), Omega=np.ones((1, 2))), {"periods": 2, "transient_periods": 1, "samples": 1})


def run_direct_pair(pool, F, Omega, options) -> float:
    """The grid's two halves in two processes at once: what two cores give the bare kernels
    here, the machine's two-process ceiling (the time of the slower half)."""
    # alternate F values: two halves of about equal work
    return max(pool.map(_half, [(F[0::2], Omega, options), (F[1::2], Omega, options)]))


def _cpu_times():
    """The machine's CPU time counters, all CPUs together (``psutil.cpu_times``)."""
    import psutil

    return psutil.cpu_times()


def steal_fraction(before, after) -> float | None:
    """The share of all CPU time between two :func:`_cpu_times` readings that the hypervisor
    gave to other guests while this machine's CPUs wanted to run (``steal``; None where the
    system does not count it)."""
    if not hasattr(before, "steal"):
        return None
    # guest time is counted in user time too (proc(5)): leave it out of the total
    fields = [f for f in before._fields if not f.startswith("guest")]
    total = sum(getattr(after, f) - getattr(before, f) for f in fields)
    return (after.steal - before.steal) / total if total > 0 else None


def cpu_seconds(srv: Server) -> float:
    """CPU time used so far by ``srv``'s processes (API, scheduler, workers), in seconds."""
    import psutil

    total = 0.0
    root = psutil.Process(srv.proc.pid)
    for proc in [root, *root.children(recursive=True)]:
        try:
            t = proc.cpu_times()
            total += t.user + t.system + t.children_user + t.children_system
        except psutil.NoSuchProcess:
            pass
    return total


def run_service(srv: Server, inputs: dict) -> tuple[float, dict, "object"]:
    """One job of ``inputs`` on ``srv``, computed (``fresh``; :func:`_harness.submit` and
    :func:`_harness.wait` raise if it was served from the result cache): its wall time, final
    statusInfo and dataset."""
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
    import multiprocessing

    axes = {"F": {"start": 0.0, "stop": 3.0, "num": args.nf}, "Omega": {"start": 0.8, "stop": 1.4, "num": args.nomega}}
    options = {"transient_periods": args.periods, "periods": args.periods}
    inputs = {"params": FIG7, "axes": axes, "options": options}
    F = np.linspace(0.0, 3.0, args.nf)[:, None]
    Omega = np.linspace(0.8, 1.4, args.nomega)[None, :]
    _warm(None)

    times: dict = {"direct": [], "pair": [], 1: [], 2: []}
    idle_cpu: dict = {1: [], 2: []}  # CPU the other (idle) server used during each service run
    steal: dict = {k: [] for k in times}  # the hypervisor's steal share during each run
    same = True
    info = {}
    # DESIGN CHOICE: both servers run through the whole benchmark and the runs of a round follow
    # each other without a pause, in an order reversed every other round. This machine's speed
    # moves by 20-30 % within tens of seconds, so the ratios of one round compare runs seconds
    # apart, not the 10-20 s a server's start put between them. Each of the three ratios
    # compares neighbours (pair | direct | 1 worker | 2 workers): the ceiling the speed-up is set
    # against is measured beside the direct run, as the speed-up's two runs are beside each other.
    # The idle server's CPU meanwhile is measured and reported (heartbeats: ~0.02 of a core)
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool, Server(1) as one, Server(2) as two:
        pool.map(_warm, [0, 1])
        servers = {1: one, 2: two}
        for srv in servers.values():
            with httpx.Client(base_url=srv.url, timeout=30) as c:  # warm the kernels (numba disk cache)
                wait(c, submit(c, "lyapunov", {"params": FIG7, "axes": {"F": {"start": 0, "stop": 1, "num": 4}},
                                               "options": {"transient_periods": 1, "periods": 2}}))
        for rnd in range(args.repeat):
            results = {}
            order = ["pair", "direct", 1, 2]
            for what in order if rnd % 2 == 0 else order[::-1]:
                j0 = _cpu_times()
                if what == "direct":
                    t, direct = run_direct(F, Omega, options)
                elif what == "pair":
                    t = run_direct_pair(pool, F, Omega, options)
                else:
                    other = servers[3 - what]
                    c0 = cpu_seconds(other)
                    t, info[what], results[what] = run_service(servers[what], inputs)
                    idle_cpu[what].append((cpu_seconds(other) - c0) / t)
                times[what].append(t)
                steal[what].append(steal_fraction(j0, _cpu_times()))
            same &= all(np.array_equal(results[w][name].values, direct[name], equal_nan=True)
                        for w in (1, 2) for name in ("lle", "lle2", "regime", "period", "escape_time", "resolved"))
    best = {k: min(v) for k, v in times.items()}
    # each round's own ratios (its four runs seconds apart), then their median: a slow spell of
    # this shared machine moves a round's times together more than it moves their ratios
    rounds = [{"speedup": times[1][i] / times[2][i], "ceiling": times["direct"][i] / times["pair"][i],
               "overhead": times[1][i] / times["direct"][i] - 1} for i in range(args.repeat)]
    for r in rounds:
        r["speedup_of_ceiling"] = r["speedup"] / r["ceiling"]
    speedup, ceiling = best[1] / best[2], best["direct"] / best["pair"]
    print(json.dumps({
        "grid": [args.nf, args.nomega], "points": args.nf * args.nomega, "periods": 2 * args.periods,
        "tasks": info[1]["chunks"], "repeat": args.repeat,
        "service_jobs_computed": True,  # each one checked (fresh, not served from the result cache)
        "direct_s": round(best["direct"], 2), "service_1_worker_s": round(best[1], 2),
        "service_2_workers_s": round(best[2], 2),
        "speedup_2_over_1": round(speedup, 3),
        "direct_two_processes_s": round(best["pair"], 2),
        "machine_ceiling_2_over_1": round(ceiling, 3),
        "speedup_of_ceiling": round(speedup / ceiling, 3),
        "overhead_1_worker_vs_direct": round(best[1] / best["direct"] - 1, 3),
        "median_of_rounds": {k: round(float(np.median([r[k] for r in rounds])), 3) for k in rounds[0]},
        "times_s": {str(k): [round(x, 2) for x in v] for k, v in times.items()},
        "idle_server_cores": {str(k): round(max(v), 3) for k, v in idle_cpu.items()},
        "steal_fraction_median": {str(k): (round(float(np.median(v)), 3) if None not in v else None)
                                  for k, v in steal.items()},
        "result_equals_direct": bool(same),
    }))

if __name__ == "__main__":
    main()
