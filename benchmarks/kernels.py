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

Fig. 15 workload (issue 17): the accuracy control at the paper's Fig. 15 parameters (Fig. 9
set, F = 10, Omega = 3: 112 RK4 steps per period at the default max_step), ``--fig15-points``
initial states drawn uniformly from its basin window x0, v0 in [-3, 3] (rayduff/paper.py),
1000 periods each (``duration = fixed``: 700 transient + 300 window; every other option at
its default, the 10 % half-step check included), both exponents. Runs alternate between
``step_control = period`` (whole periods recomputed, the control before issue 17) and
``step``, best of ``--repeat`` CPU times kept for each. Reported:

* CPU time per bounded point: a run over the points bounded under both controls, divided by
  their number (and the same over the points that escape under both); and the whole sample's
  CPU time at every default (``duration = adaptive``);
* the agreement of the outcomes: regime labels equal, escape fractions, the exponents of the
  points bounded under both; and as the scale of what a step change does to these orbits
  (a chaotic transient escapes at a time no finite step pins down), each control's own
  half-step check (``check = all``: ``resolved``) and the label agreement on the points
  resolved under both;
* the strobe-point error after 1..5 periods against scipy's DOP853 (rtol 1e-12) on the
  first ``--fig15-ref`` points: the accuracy itself, before chaos amplifies it.

    python benchmarks/kernels.py [--repeat 5] [--ref ../shared/bench/rk4_ref.c] [--only rk4|fig15]

Measured on this project's shared 2-core machine (niced, load average 1.3-2.8;
``--repeat 3 --fig15-points 1000 --fig15-ref 100``, issue 17's commit):

* Fig. 15: CPU per bounded point (537 of 1000 bounded under period, 426 under both) 8.48 ms
  period against 1.33 ms step: 6.4x (target 3x); per escaping point 1.39 against 0.89 ms; the
  whole sample 5.61 s against 1.16 s (4.8x). Refinement of the bounded points: period 16 (345)
  or 32 (192), step 4 (315) or 8 (222). Outcomes: escaped fraction 0.463 under both (stderr
  0.016); labels equal on 77.4 % of all points, on 99.1 % of those bounded under both, on
  99.7 % of the 315 resolved at half step under both (resolved: 40.3 % period, 42.5 % step):
  the rest are chaotic transients whose escape time no finite step pins down. Strobe error
  after 5 periods against DOP853 (95 points): median 6.6e-5 period, 2.9e-5 step; 90th
  percentile 1.6e-3 against 2.5e-4; max 1.5e-2 against 8.3e-3. So the step control is at least
  as accurate and 6.4x faster per bounded point. A second run (``--only fig15``, same
  options, the machine busier): 9.99 against 1.59 ms per bounded point (6.3x), the whole
  sample 6.85 against 1.29 s, and at every default (``duration = adaptive``) 3.13 against
  0.67 s (4.7x); outcome and error figures identical.
* RK4 throughput against the C kernel, same run: plain 1.06, lle 1.15 (default accuracy 1.00,
  1.10; adaptive 0.72, 1.25). The base commit's run, minutes later: 4.1e8 / 2.1e8 steps/s
  against 4.2e8 / 2.6e8 here (its C reference ran at half the speed of this run's, so only
  this: no visible cost of the per-step estimate in the lockstep loops).

Issue 20 (compile time cut 5x: one compiled ``run_period`` shared by the runners), side by side
with the commit before it (57865a3), C reference alternating, best of 3 each (/tmp scripts
running this file's ``run_rayduff``): plain 0.572 / 0.560 and lle 0.779 / 0.722 relaxed, plain
0.569 / 0.566 and lle 0.713 / 0.741 at default accuracy (before / after): the same within noise,
and outputs bit-identical on Fig. 15 and Fig. 7 samples. Fig. 15 step control, 300 points, CPU
s: 0.83 before, 0.87 after (period control 2.74 / 2.90). The target of issue 20, >= 1.0 against
C, is not met: a micro-benchmark of the plain step loop alone (64 lanes, 224 steps, 200
periods) gives 115 Msteps/s as it is, 169 without the per-step error estimate, 264 without the
estimate and the run's max|x|, max|v| (C: about 230 here); runs of up to 128 steps between
checks (every lane's numbers unchanged) gained nothing measurable, so the cost is the per-step
work in the loop, not the checks between runs.

Issue 20, narrowed step widths (9452aa6, 8ad79d3: a set with few active lanes steps at the
narrowest of 64, 16, 4 lanes that holds them, and copies and checks only those): the same A/B,
best of 3 rounds, against ca6ab08, before / after: adaptive plain 0.696 / 0.710, adaptive lle
1.142 / 1.175 (this file's single group of 1024 trajectories drains once); the fixed-duration
runs unchanged within the spread (plain 0.969 / 0.969 relaxed, 0.920 / 0.886 default; lle
0.976 / 0.984, 0.909 / 0.949). Compile time (empty cache) 59-63 s before, 67.0 s after (77.5 s
with widths 64, 32, 16, 8, 4).

Issue 20, runs without the estimate (a run whose rate bound passes needs none; a set takes the
loops without it where its run the period before had at most 8 lanes the bound did not pass,
as one run over the easy runs that follow): A/B through this file's ``run_rayduff``, the C
reference alternating, best of 4 rounds, against the commit before (b8c5ea7), ratios to C,
before / after: plain 0.732 / 0.965 relaxed, 0.675 / 0.947 default; lle 0.823 / 0.954 relaxed,
0.809 / 0.869 default; adaptive plain 0.540 / 0.695, adaptive lle 0.922 / 1.059. Earlier runs
of the same A/B on the way (5 rounds each) read 1.032 / 0.907 / 1.044 / 0.952 and 0.955 / 0.923
/ 1.000 / 0.969 (plain relaxed, default, lle relaxed, default): the run-to-run spread here is
about 5 %. The issue's >= 1.0 is met at relaxed accuracy in some runs, not in all, and not at
the default. ``--only fig15 --repeat 3 --fig15-points 1000 --fig15-ref 100``, the same minutes:
2.362 against 2.408 ms per bounded point (period 13.2 / 13.6 ms: 5.6x both), strobe errors
identical (median 2.91e-5, p90 2.47e-4). A first version that decided each run from the run
just before made Fig. 15's step control 1.36x dearer (3.35 ms): its sets' easy and hard runs
alternate within the period. Outputs bit-identical to the commit before (54 arrays at fixed
duration, 54 at every default). Not everywhere: the bound accepts, rarely, a run its estimate
would have refined; benchmarks/fig15_basin.py --n 512 --half 3 gives the same regime fractions
but 17 668 of 26 272 half-step checks agreeing against 17 670 at the commit before. Empty-cache compile of every warm-up stage
(worker.warmup.warm_all): 60.2 s before, 64.8 s after.

Issue 20, the step loops' registers (78b4535: the running maxima one vmaxpd each; 7e46f93: each
RK4 stage of the state-only loop reads the coefficients from rows of its own, so the loop body
spills nothing to the stack; 329eb36: a narrowed set's runs long where no lane failed the
period before). The same A/B against 57ee615, best of 3 rounds, before / after: plain 0.991 /
1.066 relaxed, 0.927 / 1.007 default; lle 0.985 / 0.987 relaxed, 0.951 / 0.963 default;
adaptive plain 0.703 / 0.754, adaptive lle 1.176 / 1.261. This file at b2bd1e3, ``--only rk4
--repeat 3``, twice: plain 1.066 / 1.016 and 1.093 / 1.036 (relaxed / default), lle 0.959 /
0.947 and 1.013 / 0.973, adaptive 0.755 / 1.266 and 0.752 / 1.271: plain above C at both
accuracies, lle within the ~5 % spread of it, below at the default. One full run (``--repeat
3``) read lle 0.787 / 0.761: the same code read 1.30-1.41e8 steps/s in separate processes
minutes later, against 1.36e8 for C, so that section met a slow spell of the shared machine.
The tangent loops keep one copy of the coefficients: with a copy per stage they were ~5 %
slower and their tangents differed in the last bit. Fig. 15, ``--only fig15 --repeat 3`` (500
points), the two checkouts alternating twice: 4.73x and 4.18x at 57ee615, 4.96x and 5.09x
after (step 2.56-2.66 ms against 2.78-3.16 ms per bounded point, period 13.0-13.2 ms both;
strobe error median 3.29e-5 under step, 5.0e-5 under period, both unchanged): below the 6x
target at both commits with this sample (the 5.6x of the earlier runs above had 1000 points).
Outputs bit-identical to 57ee615 (54 arrays at fixed duration, 54 at every default);
empty-cache compile 59.6 / 60.4 s at 57ee615, 57.6 / 58.0 s after, alternating.

CAUTION (b2bd1e3): numba checked a cached function against its own file only, while it holds
the code of what it calls, so until b2bd1e3 a run from a checkout whose cache beside the
sources predated an edit of another kernel file timed the old kernels (this happened to this
paragraph's first draft). The cache now lives in a folder named for a digest of the sources
(rayduff_kernels/_numba_setup.py); the A/B figures above ran with an empty NUMBA_CACHE_DIR per
checkout and are unaffected.

Issue 20, the Jacobian factored (414ad42: da/dx and da/dv in 5 and 4 operations, the products
of two coefficients read from rows of the step buffer; one tangent vector 20 -> 13
floating-point operations per RK4 stage). A/B against 02884e2, the C reference alternating, best
of 3 rounds, before / after, twice: lle 1.016 / 1.089 and 1.002 / 1.116 relaxed, 0.924 / 1.026
and 1.007 / 1.125 default; plain (code unchanged) 1.194 / 0.983 and 1.107 / 1.122 relaxed,
1.030 / 1.047 and 1.039 / 1.045 default. This file, ``--only rk4 --repeat 3``, twice: plain
1.060 / 1.085 and 1.117 / 1.100 (relaxed / default), lle 1.100 / 1.066 and 1.034 / 1.042: both
above C at both accuracies. Fig. 15 (``--repeat 3``, 500 points, the checkouts alternating
twice, a noisy hour: C itself read 1.68-2.03e8 plain steps/s against the usual 2.3e8): 4.87x
and 4.52x before, 4.30x and 4.97x after, step 3.0-3.3 ms against period 13.6-15.4 ms per bounded
point; strobe error medians unchanged (3.29e-5 step, 5.0e-5 period). Still below 6x.
The state integrated beside tangent vectors is now the state alone, bit for bit (the old dadx
shared eps*k1*v with acc, which kept LLVM from fusing that product in the tangent loops:
tests/test_kernels_lyapunov.py).

Issue 20, a failed run skips the uniform split that its own error estimate says it would fail
too (rayduff_kernels/step_control.py, ``_next_split``, SKIP_RATIO 1.25: a run whose largest
excess ratio is above 1.25 x 16 goes to split 4 at once). Labels, exponents and refinement
counts bit for bit those of 47d77bd (6 cases, 108 arrays). On this session's machine (AMD EPYC
Zen 5, AVX-512; C reads 5.3-5.5e8 plain steps/s against 2.3e8 on the machine of the figures
above), ``--only fig15 --repeat 3``, checkouts alternating 47d77bd, this, this, 47d77bd: 6.40x
and 6.25x before (step 1.49 / 1.61 ms against period 9.55 / 10.07 ms per bounded point), 6.94x
and 6.66x after (1.41 / 1.42 ms against 9.79 / 9.48); strobe error medians 3.29e-5 step, 5.0e-5
period in all four; refinement {4: 187, 8: 93} and labels_equal 0.762 unchanged. ``--only rk4
--repeat 3``, same order: plain 0.939 / 0.859 and 0.910 / 0.794 before (relaxed / default),
0.986 / 0.892 and 0.975 / 0.899 after; lle 1.064 / 1.007 and 1.069 / 1.026 before, 1.052 /
1.018 and 1.087 / 1.034 after (the easy workload's runs pass: the change is noise there). On
this machine plain is below C by 1-11 %: gcc's -march=native is znver3 here (256-bit AVX2),
numba's LLVM targets znver5; with NUMBA_CPU_NAME=znver3 rayduff plain fell to 0.86 / 0.81.
Compile time with an empty NUMBA_CACHE_DIR (worker.warmup.warm_all), alternating: 59.9 / 55.0 s
after, 55.9 / 59.9 s before.

At 0055bd5 (the step loops index the buffer's rows and the phase table in place, fewer
reference-counted arrays per run of steps; the same bits), the same machine, the whole benchmark
``--repeat 3``, checkouts alternating 971f741, this, this, 971f741: Fig. 15 6.65x, 6.66x, 7.23x,
6.52x (step 1.30, 1.30, 1.29, 1.35 ms per bounded point), strobe errors, refinements and labels
as above in all four; plain 0.971 / 0.864, 0.865 / 0.802, 0.958 / 0.903, 0.962 / 0.882 (relaxed /
default); lle 1.078 / 1.007, 1.070 / 0.998, 1.094 / 1.023, 1.085 / 1.028. No change beyond the
noise, and plain still below C here; empty-cache compile 63.6 / 60.1 s after, 62.0 / 52.3 s before.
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
#: The paper's Fig. 15 basin: the Fig. 9 set at F = 10, Omega = 3.
FIG15 = {"eps": 1.0, "mu": 1e-4, "beta": 0.5, "k1": 0.5, "k2": 0.5, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
         "Omega": 3.0, "F": 10.0}
FIG15_OPTIONS = {"duration": "fixed", "transient_periods": 700, "periods": 300}
CONTROLS = ("period", "step")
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


def fig15_sample(n: int, seed: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """``n`` initial states (x0, v0) uniform in the basin window [-3, 3]^2."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-3.0, 3.0, n), rng.uniform(-3.0, 3.0, n)


def run_fig15(x0, v0, control: str, **extra) -> tuple[float, dict]:
    """One Fig. 15 run (both exponents); returns (CPU seconds, outputs)."""
    opts = dict(FIG15_OPTIONS, step_control=control, **extra)
    t0 = time.process_time()
    out = rk.simulate(dict(FIG15, x0=x0, v0=v0), opts, tangents=2)
    return time.process_time() - t0, out


def strobe_errors(x0, v0, control: str, periods: int = 5) -> np.ndarray:
    """Per point, the largest strobe-point error max(|dx|, |dv|) / (1 + |z|) over periods
    1..``periods`` against scipy's DOP853 at rtol 1e-12 (NaN where the reference escapes)."""
    from scipy.integrate import solve_ivp

    p = FIG15
    T = 2 * np.pi / p["Omega"]
    out = rk.simulate(dict(p, x0=x0, v0=v0), {"duration": "fixed", "transient_periods": 0, "periods": periods,
                                             "samples": periods, "check": "none", "step_control": control},
                      tangents=0)

    def f(t, y):  # the model written out again, independently of the kernels
        x, v = y
        c = np.cos(p["Omega"] * t)
        return [v, p["F"] * c - (p["eps"] * p["mu"] * (1 - v * v) * v + p["eps"] * p["beta"] * v * v
                                 + p["eps"] * p["k1"] * v * x + p["eps"] * p["k2"] * v * v * x
                                 + (p["gamma"] + p["alpha"] * c) * x + p["lambda"] * x ** 3)]

    err = np.full(len(x0), np.nan)
    for i in range(len(x0)):
        ref = solve_ivp(f, (0, periods * T), [x0[i], v0[i]], method="DOP853", rtol=1e-12, atol=1e-12,
                        t_eval=T * np.arange(1, periods + 1))
        if ref.status != 0 or ref.y.shape[1] < periods or np.abs(ref.y).max() > 1e4:
            continue
        d = np.maximum(np.abs(out["x"][i] - ref.y[0]), np.abs(out["v"][i] - ref.y[1]))
        err[i] = np.max(d / (1.0 + np.hypot(ref.y[0], ref.y[1])))
    return err


def fig15_benchmark(n: int, repeat: int, n_ref: int) -> dict:
    """The Fig. 15 workload under both accuracy controls, side by side (module docstring)."""
    x0, v0 = fig15_sample(n)
    run_fig15(x0[:2], v0[:2], "period", transient_periods=1, periods=1, samples=1)  # compile outside the timing
    run_fig15(x0[:2], v0[:2], "step", transient_periods=1, periods=1, samples=1)
    full = {c: (np.inf, None) for c in CONTROLS}
    for _ in range(repeat):
        for c in CONTROLS:
            t, out = run_fig15(x0, v0, c)
            if t < full[c][0]:
                full[c] = (t, out)
    outs = {c: full[c][1] for c in CONTROLS}
    esc = {c: np.isfinite(outs[c]["escape_time"]) for c in CONTROLS}
    bounded = ~esc["period"] & ~esc["step"]
    escaped = esc["period"] & esc["step"]
    per_point = {c: {"bounded": np.inf, "escaped": np.inf} for c in CONTROLS}
    for _ in range(repeat):
        for c in CONTROLS:
            for name, sel in (("bounded", bounded), ("escaped", escaped)):
                if sel.any():
                    t, _ = run_fig15(x0[sel], v0[sel], c)
                    per_point[c][name] = min(per_point[c][name], t / sel.sum())
    # the same sample at every default (duration adaptive): what a user's basin costs
    adaptive = {c: np.inf for c in CONTROLS}
    for _ in range(repeat):
        for c in CONTROLS:
            adaptive[c] = min(adaptive[c], run_fig15(x0, v0, c, duration="adaptive")[0])
    res = {"workload": f"Fig. 15 basin sample, {n} points in [-3, 3]^2, 1000 periods (fixed), default options",
           "cpu_s_full_sample_adaptive_defaults": {c: round(adaptive[c], 3) for c in CONTROLS},
           "cpu_s_full_sample": {c: round(full[c][0], 3) for c in CONTROLS},
           "ms_per_bounded_point": {c: round(1e3 * per_point[c]["bounded"], 3) for c in CONTROLS},
           "ms_per_escaping_point": {c: round(1e3 * per_point[c]["escaped"], 3) for c in CONTROLS},
           "bounded_speedup": round(per_point["period"]["bounded"] / per_point["step"]["bounded"], 2),
           "full_sample_speedup": round(full["period"][0] / full["step"][0], 2),
           "refinement_of_bounded_points": {c: {int(k): int(m) for k, m in zip(*np.unique(
               outs[c]["refinement"][~esc[c]], return_counts=True))} for c in CONTROLS}}
    # agreement of the outcomes
    same = outs["period"]["regime"] == outs["step"]["regime"]
    res["labels_equal"] = round(float(same.mean()), 4)
    res["escaped_fraction"] = {c: round(float(esc[c].mean()), 4) for c in CONTROLS}
    res["escaped_fraction_stderr"] = round(float(np.sqrt(esc["period"].mean() * (1 - esc["period"].mean()) / n)), 4)
    if bounded.any():
        res["bounded_in_both"] = int(bounded.sum())
        res["bounded_in_both_labels_equal"] = round(float(same[bounded].mean()), 4)
        res["bounded_in_both_max_lle_difference"] = float(f"{np.abs(outs['period']['lle'] - outs['step']['lle'])[bounded].max():.3e}")
    checked = {c: run_fig15(x0, v0, c, check="all")[1] for c in CONTROLS}
    resolved = {c: checked[c]["resolved"] == 1 for c in CONTROLS}
    both = resolved["period"] & resolved["step"]
    res["resolved_at_half_step"] = {c: round(float(resolved[c].mean()), 4) for c in CONTROLS}
    res["resolved_in_both"] = int(both.sum())
    res["resolved_in_both_labels_equal"] = round(float(
        (checked["period"]["regime"] == checked["step"]["regime"])[both].mean()), 4) if both.any() else None
    # the accuracy itself: strobe errors over the first periods against DOP853
    m = min(n, n_ref)
    errs = {c: strobe_errors(x0[:m], v0[:m], c) for c in CONTROLS}
    ok = np.isfinite(errs["period"]) & np.isfinite(errs["step"])
    res["strobe_error_5_periods_vs_dop853"] = {
        c: {"points": int(ok.sum()), "median": float(f"{np.median(errs[c][ok]):.2e}"),
            "p90": float(f"{np.quantile(errs[c][ok], 0.9):.2e}"), "max": float(f"{errs[c][ok].max():.2e}")}
        for c in CONTROLS} if ok.any() else None
    return res


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--ref", type=Path, default=Path(os.environ.get("RAYDUFF_BENCH_REF", DEFAULT_REF)))
    parser.add_argument("--only", choices=("rk4", "fig15"), default=None, help="run one part only")
    parser.add_argument("--fig15-points", type=int, default=500)
    parser.add_argument("--fig15-ref", type=int, default=100, help="points checked against DOP853")
    args = parser.parse_args()
    if args.only != "rk4":
        print(json.dumps(fig15_benchmark(args.fig15_points, args.repeat, args.fig15_ref)))
    if args.only == "fig15":
        return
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
