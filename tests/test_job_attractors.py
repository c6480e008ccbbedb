"""A job's attractors in process (worker/job_attractors.py): every task of a small basin run
through :func:`worker.tasks.run_chunk`, then the stored ids, flags and metrics checked.

The case is the double well of tests/test_attractors.py at F = 0.2 (its boundary is fractal
there: DOP853 itself changes outcomes between tolerances), so twins differ and every metric has
something to measure. The metrics are recomputed here from the stored ids by direct loops, and a
lyapunov map over (v0, x0), the axes the other way round, gets the basin's ids transposed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from worker import tasks
from worker.planning import plan
from worker.spec import ScanSpec
from worker.store import JobStore
from worker.template import build_template

pytestmark = pytest.mark.timeout(300)

WELLS = {"eps": 1.0, "mu": 0.25, "beta": 0.0, "k1": 0.0, "k2": 0.0, "gamma": -1.0, "alpha": 0.0, "lambda": 1.0,
         "Omega": 1.2, "F": 0.2}
X0 = {"start": -1.5, "stop": 1.5, "num": 15}
V0 = {"start": -0.8, "stop": 0.8, "num": 14}


def run(tmp_path, kind, axes, options=None, job="j"):
    spec = ScanSpec.parse(kind, {"params": WELLS, "axes": axes, "options": {"chunk_points": 64, **(options or {})}})
    store = JobStore(str(tmp_path), job)
    store.write_template(build_template(spec, job))
    for task in plan(spec).order:
        rec = tasks.run_chunk({"root": str(tmp_path), "job_id": job, "spec": spec.dumps(), "chunk": task})
        assert rec["status"] == "done", rec
    return store.open_dataset().load()


@pytest.fixture(scope="module")
def basin(tmp_path_factory):
    return run(tmp_path_factory.mktemp("basin"), "basin", {"x0": X0, "v0": V0})


def test_metrics_follow_from_the_stored_ids(basin):
    ds = basin
    ids = ds["attractor"].values.astype(int)
    sensitive = ds["sensitive"].values.astype(int)
    n = ids.size
    assert int(ds["attractors_found"]) == 2 and 0 < sensitive.sum() < n
    # basin entropy: boxes of 5 x 5 points (incomplete ones left out), natural log
    S = []
    for i in range(0, ids.shape[0] - 4, 5):
        for j in range(0, ids.shape[1] - 4, 5):
            _, c = np.unique(ids[i:i + 5, j:j + 5], return_counts=True)
            p = c / 25
            S.append(float(-(p * np.log(p)).sum()))
    S = np.array(S)
    assert float(ds["basin_entropy"]) == pytest.approx(S.mean(), rel=1e-12)
    assert float(ds["boundary_basin_entropy"]) == pytest.approx(S[S > 0].mean(), rel=1e-12)
    # the pair sets: the offset twins (every point; differ = flagged), then grid pairs along the diagonal
    assert float(ds["uncertainty_eps"][0]) == pytest.approx(1e-6 * math.sqrt(2))
    assert int(ds["uncertainty_pairs"][0]) == n and int(ds["uncertainty_differ"][0]) == int(sensitive.sum())
    hx, hv = 3.0 / 14, 1.6 / 13
    for s, k in enumerate((1, 2, 4), start=1):
        differ = sum(ids[i, j] != ids[i + k, j + k] for i in range(15 - k) for j in range(14 - k))
        assert int(ds["uncertainty_differ"][s]) == differ and int(ds["uncertainty_pairs"][s]) == (15 - k) * (14 - k)
        assert float(ds["uncertainty_eps"][s]) == pytest.approx(k * math.hypot(hx, hv))
    # the exponent: the weighted log-log slope of f(eps), fitted here with numpy's polyfit
    eps, k_, m = (ds[v].values.astype(float) for v in ("uncertainty_eps", "uncertainty_differ", "uncertainty_pairs"))
    f = k_ / m
    use = (f > 0) & (f < 1)
    slope = np.polyfit(np.log(eps[use]), np.log(f[use]), 1, w=np.sqrt(m[use] * f[use] / (1 - f[use])))[0]
    assert float(ds["uncertainty_exponent"]) == pytest.approx(slope, rel=1e-9)
    assert 0 <= float(ds["uncertainty_exponent"]) < 0.5  # a fractal boundary: well below a smooth one's 1
    # fractions with and without the flagged points
    robust = ids[sensitive == 0]
    for a in range(2):
        assert float(ds["attractor_fraction"][a]) == pytest.approx(np.mean(ids == a))
        assert float(ds["attractor_fraction_robust"][a]) == pytest.approx(np.mean(robust == a))
        assert float(ds["attractor_fraction_robust_stderr"][a]) == pytest.approx(
            math.sqrt(np.mean(robust == a) * (1 - np.mean(robust == a)) / robust.size))
    assert float(ds["escaped_fraction_robust"]) == pytest.approx(np.mean(robust == -1))
    assert float(ds["sensitive_fraction"]) == pytest.approx(sensitive.mean())


def test_integrity_measures_follow_from_the_stored_ids_by_brute_force(basin):
    """LIM: from each attractor's strobe points to the nearest grid point of another outcome
    (or the window's edge, half a step beyond the outer points), less half a step; IF: the same
    from the basin point farthest inside; searched over every pair of points here."""
    ds = basin
    ids = ds["attractor"].values.astype(int)
    x, v = ds["x0"].values, ds["v0"].values
    hx, hv = x[1] - x[0], v[1] - v[0]
    h = max(hx, hv)
    assert float(ds["integrity_resolution"]) == pytest.approx(h)
    X, V = np.meshgrid(x, v, indexing="ij")
    lo, hi = (x[0] - hx / 2, v[0] - hv / 2), (x[-1] + hx / 2, v[-1] + hv / 2)

    def to_boundary(px, pv, a):
        other = ids != a
        near = np.hypot(X[other] - px, V[other] - pv).min() if other.any() else np.inf
        return min(near, px - lo[0] + h / 2, hi[0] - px + h / 2, pv - lo[1] + h / 2, hi[1] - pv + h / 2) - h / 2

    for a in range(int(ds["attractors_found"])):
        pts = np.stack([ds["attractor_x"].values[a], ds["attractor_v"].values[a]], axis=1)
        pts = pts[np.isfinite(pts).all(axis=1)]
        lim = min(to_boundary(px, pv, a) for px, pv in pts)
        assert float(ds["attractor_lim"][a]) == pytest.approx(max(lim, 0.0), abs=1e-12)
        # IF through the window's frame one step out, as the disc search counts the edge
        frame = max(min(np.hypot(X[ids != a] - px, V[ids != a] - pv).min() if (ids != a).any() else np.inf,
                        px - (x[0] - hx), x[-1] + hx - px, pv - (v[0] - hv), v[-1] + hv - pv)
                    for px, pv in zip(X[ids == a], V[ids == a]))
        assert float(ds["attractor_integrity_factor"][a]) == pytest.approx(max(frame - h / 2, 0.0), abs=1e-12)
        assert float(ds["attractor_integrity_factor"][a]) >= float(ds["attractor_lim"][a])


def test_a_lyapunov_map_over_v0_x0_gets_the_basins_ids_and_twins_can_be_off(basin, tmp_path):
    lya = run(tmp_path / "a", "lyapunov", {"v0": V0, "x0": X0})
    assert lya["attractor"].dims == ("v0", "x0")
    np.testing.assert_array_equal(lya["attractor"].values, basin["attractor"].values.T)
    np.testing.assert_array_equal(lya["sensitive"].values, basin["sensitive"].values.T)
    for name in ("attractor_lim", "attractor_integrity_factor"):  # the same discs whatever the axes' order
        np.testing.assert_allclose(lya[name].values, basin[name].values, rtol=1e-12)
    off = run(tmp_path / "b", "basin", {"x0": X0, "v0": V0}, {"sensitivity": False})
    np.testing.assert_array_equal(off["regime"].values, basin["regime"].values)
    assert (off["sensitive"].values == -1).all()  # not checked
    assert np.isnan(off["attractor_fraction_robust"].values).all() and np.isnan(float(off["sensitive_fraction"]))
    assert int(off["uncertainty_pairs"][0]) == 0  # no twins: the grid pairs alone
    # the points' own outcomes do not depend on their twins: where both runs found the same
    # attractors, the same ids
    assert int(off["attractors_found"]) == 2
    np.testing.assert_array_equal(off["attractor"].values, basin["attractor"].values)
    # a lyapunov map over other parameters carries none of it
    other = ScanSpec.parse("lyapunov", {"axes": {"F": {"values": [0.1, 0.2]}, "x0": {"values": [0.0, 1.0]}}})
    assert "attractor" not in {v.name for v in other.kind_obj.variables(other)}


def test_both_twins_a_short_catalogue_and_the_lyapunov_maps_plot(basin, tmp_path):
    from worker.figures import figure

    both = run(tmp_path / "c", "basin", {"x0": X0, "v0": V0}, {"twin": "both", "max_attractors": 1})
    # the offset twin is the same run as the default's; a point is flagged when either twin differs
    flagged, flagged_offset = both["sensitive"].values == 1, basin["sensitive"].values == 1
    assert (flagged >= flagged_offset).all() and flagged.sum() > flagged_offset.sum()
    assert int(both["uncertainty_differ"][0]) == int(flagged_offset.sum())  # the pair set of the offset twins
    # one catalogue entry for two attractors: both keep their ids, the count says two
    assert both.sizes["attractor_id"] == 1 and int(both["attractors_found"]) == 2
    np.testing.assert_array_equal(both["attractor"].values, basin["attractor"].values)
    assert float(both["attractor_fraction"][0]) == pytest.approx(np.mean(both["attractor"].values == 0))
    # a lyapunov map over x0, v0 draws its attractors beside its exponent
    lya = run(tmp_path / "d", "lyapunov", {"x0": X0, "v0": V0}, {"sensitivity": False})
    titles = [ax.get_title() for ax in figure(lya).axes]
    assert any(t.startswith("attractors (2)") for t in titles), titles
