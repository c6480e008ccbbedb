"""RK4 throughput of rayduff's kernels beside the C reference kernel, measured in one run.

Workload (../shared/bench/README.md): the paper's Fig. 7 parameters, x0 = v0 = 1, 1024
trajectories with F in linspace(0, 3), 100 forcing periods of 200 RK4 steps, one thread.
Modes: ``plain`` (state only) and ``lle`` (state + one tangent vector renormalised every
period). The C reference is compiled with ``gcc -O3 -march=native`` and run in this same
invocation; runs alternate (C, rayduff, C, rayduff, ...) and the best of ``--repeat`` is kept
for each, since this machine is shared and noisy. Ratio = rayduff steps/s / C steps/s.

rayduff runs with ``duration = fixed`` (every trajectory the same 100 periods, the C kernel's
workload) and is measured twice: with its accuracy control relaxed to RK4's stability limit
(``accuracy=2.5``: exactly the C kernel's work, plus exact escape detection) and with the
default accuracy control (periods whose h*rate exceeds the threshold are recomputed at a finer step, so
it does more work per nominal step; steps/s counts nominal steps only). A last figure per mode,
``rayduff_adaptive_steps_per_s``, is the adaptive-duration runner on the same trajectories
(relaxed accuracy, every period it integrated counted, rejected windows included): the
lockstep efficiency of refilled lanes, not the same workload as the C kernel's.

    python benchmarks/kernels.py [--repeat 5] [--ref ../shared/bench/rk4_ref.c]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed copy

import rayduff_kernels as rk

HERE = Path(__file__).resolve().parent
DEFAULT_REF = HERE.parent.parent / "shared" / "bench" / "rk4_ref.c"
N_TRAJ, PERIODS, STEPS, FMIN, FMAX = 1024, 100, 200, 0.0, 3.0
FIG7 = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
        "Omega": 1.0, "x0": 1.0, "v0": 1.0}


def build_reference(source: Path) -> Path:
    exe = Path(tempfile.mkdtemp()) / "rk4_ref"
    subprocess.run(["gcc", "-O3", "-march=native", "-o", str(exe), str(source), "-lm"], check=True)
    return exe


def run_reference(exe: Path, mode: str) -> float:
    out = subprocess.run([str(exe), mode, str(N_TRAJ), str(PERIODS), str(STEPS), str(FMIN), str(FMAX)],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)["rk4_steps_per_s"]


def run_rayduff(mode: str, accuracy: float, duration: str = "fixed") -> float:
    params = dict(FIG7, F=np.linspace(FMIN, FMAX, N_TRAJ))
    options = {"transient_periods": 0, "warmup_periods": 0, "periods": PERIODS, "samples": 1, "max_step": 10.0,
               "min_steps_per_period": STEPS, "check": "none", "accuracy": accuracy, "duration": duration}
    tangents = 0 if mode == "plain" else 1
    t0 = time.perf_counter()
    out = rk.simulate(params, options, tangents=tangents)
    wall = time.perf_counter() - t0
    # rayduff rounds the step count up its ladder (200 -> 224): count the steps it really took
    if duration == "adaptive":
        return float(out["periods_run"].sum()) * int(out["steps_per_period"].max()) / wall
    return N_TRAJ * PERIODS * int(out["steps_per_period"].max()) / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--ref", type=Path, default=Path(os.environ.get("RAYDUFF_BENCH_REF", DEFAULT_REF)))
    args = parser.parse_args()
    exe = build_reference(args.ref)
    for mode in ("plain", "lle"):
        run_rayduff(mode, 2.5)  # compile or load from the disk cache outside the timing
        run_rayduff(mode, 2.5, "adaptive")
        c_best = same_best = ctrl_best = adapt_best = 0.0
        for _ in range(args.repeat):
            c_best = max(c_best, run_reference(exe, mode))
            same_best = max(same_best, run_rayduff(mode, 2.5))
            ctrl_best = max(ctrl_best, run_rayduff(mode, rk.ScanOptions().accuracy))
            adapt_best = max(adapt_best, run_rayduff(mode, 2.5, "adaptive"))
        print(json.dumps({
            "mode": mode, "c_steps_per_s": float(f"{c_best:.4e}"),
            "rayduff_steps_per_s": float(f"{same_best:.4e}"), "ratio": round(same_best / c_best, 3),
            "rayduff_default_accuracy_steps_per_s": float(f"{ctrl_best:.4e}"),
            "ratio_default_accuracy": round(ctrl_best / c_best, 3),
            "rayduff_adaptive_steps_per_s": float(f"{adapt_best:.4e}"),
            "ratio_adaptive": round(adapt_best / c_best, 3),
        }))


if __name__ == "__main__":
    main()
