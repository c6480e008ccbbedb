"""Sensitivity twins on the Fig. 15 basin (issue 20 item 3): CPU time of one mode, kernels directly.

    PYTHONPATH=. python benchmarks/twins.py twins|fixed|points OUT.npz [n=100]

twins: final_state_sensitivity at every default; fixed: simulate with duration fixed, no
twins; points: simulate at defaults (no twins). 100 x 100 grid of x0, v0 in [-3, 3]^2.
Measured back to back on the shared 2-core machine (niced, load ~2), CPU seconds:
full twins (696d5fd) 25.03, stopped twins (this branch) 19.14, fixed without twins 19.47,
adaptive points alone 11.98: (a)/(c) 1.29, (b)/(c) 0.98 (target 0.8 not reached). Sensitive
share 0.2247 (SE 0.0042) both; flags, attractor ids and every point output identical.
At d6fe151 (twins of escaped points stop at the nearest periodic point's cycle; the kernels'
narrowed widths), idle machine, alternating: fixed 17.15 / 14.73 / 15.95 s, twins 16.53 / 15.51
/ 17.34 s (0.96x, 1.05x, 1.09x), adaptive points alone 10.79 s; twin periods 1 871 680 ->
1 624 438 against the commit before, ids and flags identical (share 0.2246, SE 0.0042).
At b2bd1e3 (step loops without register spills, a narrowed set's long runs), alternating: fixed
13.87 / 13.12 s, twins 13.93 / 13.72 s (1.00x, 1.05x; target 0.8x); share 0.2246, SE 0.0042.
At a4390d3 (a failed run skips the split its own estimate says it would fail), a faster machine
(AMD EPYC Zen 5), alternating: fixed 7.55 / 7.50 s, twins 9.44 / 9.60 s (1.25x, 1.28x; target
0.8x); share 0.2246, SE 0.0042. Points alone 5.61 / 5.87 s beside fixed 7.17 s (0.78x, 0.82x):
0.8x leaves the twins next to nothing. Twins only where a first pass shows mixed outcomes
nearby would not give it: of this grid's points 19.1 % have a 3 x 3 neighbourhood of one
attractor id, their twins take 7.5 % of the twin periods (121 763 of 1 624 438: twins that
agree stop early already, at ``cycle_tol``), and 4.2 % of them are sensitive, so leaving them
unchecked would move the share by 0.008, twice its standard error.
"""
import sys, time
import numpy as np
import rayduff_kernels as rk
from rayduff_kernels.sensitivity import final_state_sensitivity
FIG15 = {"eps": 1.0, "mu": 1e-4, "beta": 0.5, "k1": 0.5, "k2": 0.5, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
         "Omega": 3.0, "F": 10.0}
mode, out = sys.argv[1], sys.argv[2]
n = int(sys.argv[3]) if len(sys.argv) > 3 else 100
ax = np.linspace(-3, 3, n)
X0, V0 = np.meshgrid(ax, ax, indexing="ij")
p = dict(FIG15, x0=X0, v0=V0)
warm = dict(FIG15, x0=np.array([0.1, 0.2]), v0=np.array([0.0, 0.1]))
t0 = time.process_time()
if mode == "fixed":
    rk.simulate(warm, {"duration": "fixed"})
else:
    final_state_sensitivity(warm) if mode == "twins" else rk.simulate(warm)
print("warm", round(time.process_time() - t0, 1), flush=True)
t0 = time.process_time(); w0 = time.perf_counter()
if mode == "twins":
    r = final_state_sensitivity(p)
    pts = r["points"]
    extra = {"attractor": r["attractor"], "twin_attractor": r["twin_attractor"][0], "sensitive": r["sensitive"],
             "twin_periods_run": r["twins"][0]["periods_run"], "twin_regime": r["twins"][0]["regime"]}
    if "stopped" in r["twins"][0]:
        extra["twin_stopped"] = r["twins"][0]["stopped"]
elif mode == "fixed":
    pts = rk.simulate(p, {"duration": "fixed"}); extra = {}
else:
    pts = rk.simulate(p); extra = {}
cpu = time.process_time() - t0; wall = time.perf_counter() - w0
print(mode, "cpu", round(cpu, 2), "wall", round(wall, 2), flush=True)
if mode == "twins":
    s = extra["sensitive"].ravel(); f = s.mean(); se = np.sqrt(f * (1 - f) / s.size)
    print("sensitive share", f, "se", se)
np.savez(out, cpu=cpu, wall=wall, **{"p_" + k: v for k, v in pts.items()}, **extra)
