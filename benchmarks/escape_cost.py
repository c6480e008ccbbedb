"""What the Fig. 15 basin's escaping orbits cost: points and their twins, escaped and bounded
apart, and what a smaller escape radius would change (issue 20, must shows 2 and 4).

The grid of benchmarks/twins.py (100 x 100 initial conditions in [-3, 3]^2 at the paper's Fig. 15
set, every default). The points are run once (:func:`rayduff_kernels.simulate`) and split by
outcome; then each part is run again alone, as points and as points with their sensitivity
twins (:func:`rayduff_kernels.simulate_twins`), CPU seconds (``time.process_time``). The twins of
one part run without the other part's points, so a twin of an escaped point finds no periodic
neighbour's cycle to stop at (on the whole grid 53 of 4571 do): the escaped part's twin figure is
an upper bound of what those twins cost on the whole grid.

Reported per part: points, CPU seconds, periods integrated, and microseconds of CPU per
period; the twins' CPU seconds and periods. Then, for ``--radii``, the points run with
``escape_radius`` set to each: CPU seconds, the share of points whose outcome and regime are
those at the default radius, and the largest and median change of an escaped point's escape time
(time units). The default radius (1e5) stays: at these parameters orbits pass |v| = 1e4 and
come back (:class:`rayduff_kernels.ScanOptions`), and the table shows that below 1e3 escape
times move by whole periods (the forcing period is 2.09) and below 100 bounded orbits are
labelled escaped.

    python benchmarks/escape_cost.py [--n 100 --radii 50,100,300,1000]

Issue 20, at 0055bd5 on an AMD EPYC Zen 5 (2 cores, otherwise idle): the points 5.48 s; the
4571 escaped points (45.7 %) 1.83 s of it while running 65 periods each (296 830 in all) against
the bounded points' 458 (3.71 s, 2 487 804 periods): 6.17 us a period against 1.49 us, since an
orbit that climbs towards the escape radius is recomputed at finer and finer steps (refinement
4096 for every one of them). Their twins took 1.85 s more (682 307 periods; an upper bound, see
above), the bounded points' twins 1.62 s. So the escaped points and their twins are about 40 %
of this basin's CPU: the largest single part of the work that must shows 2 and 4 ask to cut.
Yet the climb's finest steps are not where it goes: with ``max_refinement`` 256, 64 or 16 (not
4096) the escaped points took 1.73-1.76 s against 1.81 s (exploratory run), so the cost is the
escaping orbits' long wandering at splits up to 16, in the recomputation of flagged runs.
Radii: 100 moved escape times by 13.4 (median) to 53.1, 300 by 3.0 to 3.6, 1000 by 0.46 to 0.88,
all outcomes kept, at 4.39, 5.21 and 5.33 s; 50 labelled 38 % of the points otherwise
(exploratory run). A radius below 1e5 therefore saves little before it changes results.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed copy

import rayduff_kernels as rk
from rayduff_kernels.sensitivity import simulate_twins

from kernels import FIG15  # the paper's Fig. 15 set, as benchmarks/kernels.py runs it


def cpu(fn, *args, **kwargs):
    """(CPU seconds of this process, result) of ``fn(*args, **kwargs)``."""
    t0 = time.process_time()
    out = fn(*args, **kwargs)
    return time.process_time() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100, help="grid side")
    ap.add_argument("--radii", default="50,100,300,1000", help="escape radii to compare with the default")
    args = ap.parse_args()
    ax = np.linspace(-3.0, 3.0, args.n)
    X0, V0 = np.meshgrid(ax, ax, indexing="ij")
    x0, v0 = X0.ravel(), V0.ravel()
    simulate_twins(dict(FIG15, x0=np.array([0.1, 0.2]), v0=np.array([0.0, 0.1])))  # kernels loaded first

    t_all, ref = cpu(rk.simulate, dict(FIG15, x0=x0, v0=v0))
    escaped = ref["outcome"] == int(rk.Outcome.ESCAPED)
    parts = {}
    for name, sel in (("escaped", escaped), ("bounded", ~escaped)):
        params = dict(FIG15, x0=x0[sel], v0=v0[sel])
        t_pts, pts = cpu(rk.simulate, params)
        t_both, (_, twins) = cpu(simulate_twins, params)
        periods = int(pts["periods_run"].sum())
        parts[name] = {
            "points": int(sel.sum()), "points_cpu_s": round(t_pts, 2), "points_periods": periods,
            "us_per_period": round(1e6 * t_pts / max(1, periods), 2),
            "twins_cpu_s": round(t_both - t_pts, 2), "twins_periods": int(twins[0]["periods_run"].sum()),
        }
    radii = []
    for radius in (float(r) for r in args.radii.split(",") if r):
        t_r, out = cpu(rk.simulate, dict(FIG15, x0=x0, v0=v0), {"escape_radius": radius})
        moved = np.abs(out["escape_time"][escaped] - ref["escape_time"][escaped])
        radii.append({
            "escape_radius": radius, "cpu_s": round(t_r, 2),
            "outcome_same": round(float(np.mean(out["outcome"] == ref["outcome"])), 4),
            "regime_same": round(float(np.mean(out["regime"] == ref["regime"])), 4),
            "escape_time_change_median": round(float(np.nanmedian(moved)), 3) if moved.size else None,
            "escape_time_change_max": round(float(np.nanmax(moved)), 3) if moved.size else None,
        })
    print(json.dumps({"grid": [args.n, args.n], "points_cpu_s": round(t_all, 2),
                      "escaped_share": round(float(escaped.mean()), 4), "parts": parts,
                      "default_escape_radius": rk.ScanOptions().escape_radius, "radii": radii}))


if __name__ == "__main__":
    main()
