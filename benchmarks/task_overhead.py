"""Where the service's overhead over the direct call goes: benchmarks/scaling.py's map run as its
job's tasks in this one process, beside the kernels called directly on the same grid.

benchmarks/scaling.py reports the overhead of the service with 1 worker over the kernels
called directly (issue 20, must show 3: target <= 10 %). This takes that figure apart without
the service: no HTTP, no dask, no second process. Each round runs, back to back in one process
(the order reversed every other round), on the same map (exponents over F x Omega at the
paper's Fig. 7 parameters, the service's default options, 128 x 48 points):

* ``direct``: :func:`rayduff_kernels.simulate` on the whole grid, the half-step check on its
  10 % sample included (what scaling.py's direct run times);
* ``direct_no_check``: the same without the check, so ``direct - direct_no_check`` is the
  check's share of the direct call;
* ``slices_no_check``: the same kernels on each of the job's chunks in turn (the plan's blocks,
  :func:`worker.planning.plan`), without the check: the chunking's cost to the kernels alone
  (each call's step-count groups end in a drain, its last long trajectories stepping in a
  part-empty lane set);
* ``tasks``: the job itself, as a worker runs it (:func:`worker.tasks.run_chunk` on every
  task in the plan's order, the store in a temporary folder): the template, the check tasks,
  the chunk tasks, each timed.

and reports, as medians of the rounds' own ratios:

* ``tasks_over_direct``: (template + check tasks + chunk tasks) / direct - 1, the overhead the
  service's 1-worker run would show if dask and HTTP cost nothing;
* ``slices_over_whole``: slices_no_check / direct_no_check - 1 (the drains);
* ``check_tasks_over_direct_check``: check tasks / (direct - direct_no_check) - 1;
* ``chunk_task_bookkeeping_ms``: (chunk tasks - slices_no_check) / chunks, per chunk task: what a
  chunk task costs beyond its kernels (the resolution comparison, the zarr writes of every
  variable, its record);
* ``template_s``.

The stored result is compared with the direct call's, bit for bit (``result_equals_direct``).
Wall times (``time.perf_counter``); the kernels are loaded from numba's disk cache first.

    python benchmarks/task_overhead.py [--nf 128 --nomega 48 --periods 300 --repeat 3]

Issue 20, at 971f741 on an AMD EPYC Zen 5 (2 cores, otherwise idle). ``--repeat 5``: direct
3.74-4.07 s, without the check 2.82-3.22 s, the chunks' kernels 3.24-3.34 s, chunk tasks
3.19-3.57 s, check tasks 0.70-0.84 s, template 0.07-0.24 s; medians of rounds: tasks over direct
+9.8 %, slices over whole +10.6 %, chunk-task bookkeeping 7 ms, check tasks -11.6 % of the
direct call's check. ``--repeat 3`` just before: +24.9 %, +8.6 %, 31 ms, +27.9 % (direct 3.32-3.85
s). The machine's speed drifts by 10-15 % between runs seconds apart, and the check's share and
the bookkeeping are differences of two such times, so only the drains' figure (+8.6 %, +10.6 %;
1.05-1.12x in other alternating runs) is steady: it alone is most of the 10 % that
benchmarks/scaling.py's overhead target allows. Each chunk's call ends its step-count groups in
a drain (8 chunks of 128 x 6 points: 11 groups against the whole grid's 4). Lockstep widths 32
and 8 added to 64, 16, 4 (``lanes.STEP_WIDTHS``) left the drains as they were (1.05-1.12x either
way, alternating runs): a group's tail is its last long trajectories, stepped a few at a time,
and a narrower set does not make their steps faster.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed copy

import rayduff_kernels as rk
from worker import tasks
from worker.planning import plan
from worker.spec import ScanSpec
from worker.store import JobStore
from worker.template import build_template

from scaling import FIG7  # the same map as benchmarks/scaling.py's
COMPARED = ("lle", "lle2", "regime", "period", "escape_time", "resolved")


def timed(fn, *args, **kwargs):
    """(wall seconds, result) of ``fn(*args, **kwargs)``."""
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t0, out


def run_direct(F, Omega, options, check: str) -> tuple[float, dict]:
    return timed(rk.simulate, dict(FIG7, F=F, Omega=Omega), dict(options, samples=1, check=check))


def run_slices(the_plan, F, Omega, options) -> float:
    """The kernels on each chunk of the plan in turn, without the check: wall seconds."""
    total = 0.0
    for _, block in the_plan:
        f, om = block["F"], block["Omega"]
        total += run_direct(F[f], Omega[:, om], options, "none")[0]
    return total


def run_tasks(spec, the_plan) -> tuple[dict, dict]:
    """The job's template and every task, in the plan's order, in a temporary store: the wall
    seconds of each kind ({"template", "check", "chunk"}) and the stored variables."""
    root = tempfile.mkdtemp(prefix="rayduff-overhead-")
    try:
        job = "overhead"
        times = {"template": 0.0, "check": 0.0, "chunk": 0.0}
        times["template"] = timed(lambda: JobStore(root, job).write_template(build_template(spec, job)))[0]
        task = {"root": root, "job_id": job, "spec": spec.dumps()}
        for i in the_plan.order:
            dt, rec = timed(tasks.run_chunk, {**task, "chunk": i})
            if rec["status"] != "done":
                raise RuntimeError(f"task {i}: {rec}")
            times["check" if the_plan.is_check(i) else "chunk"] += dt
        ds = JobStore(root, job).open_dataset().load()
        return times, {name: ds[name].values for name in COMPARED}
    finally:
        shutil.rmtree(root, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nf", type=int, default=128)
    ap.add_argument("--nomega", type=int, default=48)
    ap.add_argument("--periods", type=int, default=300, help="transient periods, and recorded periods")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    axes = {"F": {"start": 0.0, "stop": 3.0, "num": args.nf}, "Omega": {"start": 0.8, "stop": 1.4, "num": args.nomega}}
    options = {"transient_periods": args.periods, "periods": args.periods}
    spec = ScanSpec.parse("lyapunov", {"params": FIG7, "axes": axes, "options": options})
    the_plan = plan(spec)
    F = np.linspace(0.0, 3.0, args.nf)[:, None]
    Omega = np.linspace(0.8, 1.4, args.nomega)[None, :]
    # load every kernel this run uses from numba's cache (or compile it) before timing
    rk.simulate(dict(FIG7, F=np.zeros((2, 1)), Omega=np.ones((1, 2))), {"periods": 2, "transient_periods": 1, "samples": 1})
    tasks.warm_kernels()

    times: dict[str, list[float]] = {k: [] for k in ("direct", "direct_no_check", "slices_no_check", "template",
                                                     "check_tasks", "chunk_tasks")}
    same = True
    for rnd in range(args.repeat):
        order = ["direct", "direct_no_check", "slices", "tasks"]
        for what in order if rnd % 2 == 0 else order[::-1]:
            if what == "direct":
                t, direct = run_direct(F, Omega, options, "sample")
                times["direct"].append(t)
            elif what == "direct_no_check":
                times["direct_no_check"].append(run_direct(F, Omega, options, "none")[0])
            elif what == "slices":
                times["slices_no_check"].append(run_slices(the_plan, F, Omega, options))
            else:
                kinds, stored = run_tasks(spec, the_plan)
                times["template"].append(kinds["template"])
                times["check_tasks"].append(kinds["check"])
                times["chunk_tasks"].append(kinds["chunk"])
        same &= all(np.array_equal(stored[name], direct[name], equal_nan=True) for name in COMPARED)

    def median(values) -> float:
        return float(np.median(values))

    r = range(args.repeat)
    t = times
    rounds = {
        "tasks_over_direct": [(t["template"][i] + t["check_tasks"][i] + t["chunk_tasks"][i]) / t["direct"][i] - 1 for i in r],
        "slices_over_whole": [t["slices_no_check"][i] / t["direct_no_check"][i] - 1 for i in r],
        "check_tasks_over_direct_check": [t["check_tasks"][i] / (t["direct"][i] - t["direct_no_check"][i]) - 1 for i in r],
        "chunk_task_bookkeeping_ms": [1e3 * (t["chunk_tasks"][i] - t["slices_no_check"][i]) / the_plan.n_chunks for i in r],
    }
    print(json.dumps({
        "grid": [args.nf, args.nomega], "points": args.nf * args.nomega, "periods": 2 * args.periods,
        "chunks": the_plan.n_chunks, "check_tasks": the_plan.n_tasks - the_plan.n_chunks, "repeat": args.repeat,
        "median_of_rounds": {k: round(median(v), 3) for k, v in rounds.items()},
        "template_s": round(median(t["template"]), 3),
        "times_s": {k: [round(x, 3) for x in v] for k, v in t.items()},
        "result_equals_direct": bool(same),
    }))


if __name__ == "__main__":
    main()
