"""Refined basin maps get attractor ids, and the attractors decide refinement (in process).

The case is tests/test_attractors_live.py's double well (gamma = -1, mu = 0.25, F = 0.1,
Omega = 1.2): a period-1 orbit in each well, with exponents equal to 1e-6 (the wells are mirror
images), so regime, period and exponent alone cannot tell the two basins apart. A refined basin
of 65 x 65 points (4 levels, 9 chunks) runs every task through :func:`worker.tasks.run_chunk`,
and its results are checked against the kernels run on the whole grid at once, points and twins
identified together in one block (``rayduff_kernels.final_state_sensitivity``: no chunks, no
store, no merge), and against the unrefined job of the same grid:

* every computed point: its id, its sensitivity flag and every per-point variable equal the direct
  computation's; every inferred point: its id equals the direct computation's (the boundary is
  smooth here: not one differs), its flag reads not_checked, its half-step check not checked;
* without the cycle key the map would be wrong: on the coarse lattice of the direct results,
  cells that regime, period and exponent call uniform hold both wells' points;
* the fractions are of every point, the sensitive share and the twins' pair set of the computed
  points, as their attributes say; the same map cut into other chunks gives the same result.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import rayduff_kernels as rk
from worker import tasks
from worker.kind_support import job_attractors as JA
from worker.lattice import lattice, strides, uniform_cells
from worker.planning import plan
from worker.spec import ScanSpec
from worker.store import JobStore
from worker.template import build_template

pytestmark = pytest.mark.timeout(300)

WELLS = {"eps": 1.0, "mu": 0.25, "beta": 0.0, "k1": 0.0, "k2": 0.0, "gamma": -1.0, "alpha": 0.0, "lambda": 1.0,
         "Omega": 1.2, "F": 0.1}
N, LEVELS = 65, 4
AXES = {"x0": {"start": -1.5, "stop": 1.5, "num": N}, "v0": {"start": -0.8, "stop": 0.8, "num": N}}
PER_POINT = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")


def run(root, options):
    shutil.rmtree(root, ignore_errors=True)
    spec = ScanSpec.parse("basin", {"params": WELLS, "axes": AXES, "options": options})
    store = JobStore(str(root), "j")
    store.write_template(build_template(spec, "j"))
    for task in plan(spec).order:
        rec = tasks.run_chunk({"root": str(root), "job_id": "j", "spec": spec.dumps(), "chunk": task})
        assert rec["status"] == "done", rec
    store.mark_finished("successful", attrs=spec.kind_obj.finished_attrs(spec, store))
    return spec, store.open_dataset().load()


@pytest.fixture(scope="module")
def direct():
    """The kernels on the whole grid at once, the points and their twins identified in one block."""
    x0, v0 = np.meshgrid(np.linspace(-1.5, 1.5, N), np.linspace(-0.8, 0.8, N), indexing="ij")
    return rk.final_state_sensitivity(dict(WELLS, x0=x0, v0=v0), rk.ScanOptions(samples=1))


@pytest.fixture(scope="module")
def refined(tmp_path_factory):
    spec, ds = run(tmp_path_factory.mktemp("refined"), {"refine": True, "refine_levels": LEVELS, "chunk_points": 1024})
    assert plan(spec).n_chunks == 9
    return spec, ds


def test_computed_and_inferred_ids_equal_the_direct_computation(refined, direct):
    spec, ds = refined
    computed = ds["computed"].values == 1
    inferred = ds["computed"].values == 0
    assert (computed | inferred).all() and 0.2 < computed.mean() < 0.9
    ids, want = ds["attractor"].values.astype(int), np.asarray(direct["attractor"])
    assert int(ds["attractors_found"]) == 2 and set(np.unique(want)) == {-1, 0, 1}
    np.testing.assert_array_equal(ids[computed], want[computed])
    wrong = int(np.sum(ids[inferred] != want[inferred]))
    print(f"{computed.sum()} computed, {inferred.sum()} inferred, {wrong} inferred ids differ from direct")
    assert wrong == 0
    for name in PER_POINT:  # computed points: the kernels at that point
        np.testing.assert_array_equal(ds[name].values[computed], direct["points"][name][computed], err_msg=name)
    sensitive = ds["sensitive"].values
    np.testing.assert_array_equal(sensitive[computed], np.asarray(direct["sensitive"])[computed])
    assert (sensitive[inferred] == -1).all() and (ds["resolved"].values[inferred] == -1).all()
    # every inferred point shares the attractor of a computed point, named in attractor_source
    source = ds["attractor_source"].values.astype(np.int64)
    flat = np.arange(N * N).reshape(N, N)
    assert np.array_equal(source[computed], flat[computed]) and computed.ravel()[source[inferred]].all()
    # an aperiodic orbit is never inferred (none here: every bounded orbit is one of the two cycles)
    assert not np.isin(ds["regime"].values[inferred], (2, 3, 5)).any()


def test_a_basins_twins_decide_and_only_cells_of_two_steps_are_inferred(tmp_path):
    """Over x0, v0 (defaults but a twin offset of about a grid step, so that twins near the wells'
    boundary reach the other well): every point of the 2-step lattice is computed (cells of at
    most MAX_INFERRED_CELL = 2 steps inferred), each computed point's twin_differs is the direct
    computation's sensitivity flag, and no inferred point has a flagged point among the 4 x 4
    lattice points around its cell (they decide as a never-uniform value)."""
    options = {"refine": True, "refine_levels": LEVELS, "chunk_points": 1024, "twin_offset": 0.05}
    spec, ds = run(tmp_path / "offset", options)
    assert JA.MAX_INFERRED_CELL == 2 and spec.kind_obj.refine_max_cell(spec) == 2
    x0, v0 = np.meshgrid(np.linspace(-1.5, 1.5, N), np.linspace(-0.8, 0.8, N), indexing="ij")
    direct = rk.final_state_sensitivity(dict(WELLS, x0=x0, v0=v0), rk.ScanOptions(samples=1, twin_offset=0.05))
    computed = ds["computed"].values == 1
    inferred = ds["computed"].values == 0
    on2 = np.zeros((N, N), dtype=bool)
    on2[np.ix_(lattice(N, 2), lattice(N, 2))] = True
    assert computed[on2].all() and inferred.any()
    differs = ds[JA.TWIN_DIFFERS].values
    want = np.asarray(direct["sensitive"])
    assert want[computed].sum() >= 10, int(want[computed].sum())  # the wells' boundary: twins in the other well
    np.testing.assert_array_equal(differs[computed], want[computed])
    assert (differs[inferred] == -1).all()
    for i, j in zip(*np.nonzero(inferred)):
        i0, j0 = i - i % 2, j - j % 2
        block = want[max(i0 - 2, 0):i0 + 5:2, max(j0 - 2, 0):j0 + 5:2]
        assert not (block == 1).any(), (i, j)


def test_a_larger_max_cell_infers_more_of_the_same_map(tmp_path, refined, direct):
    """refine_max_cell 8 (the coarse lattice's spacing: no limit) infers more points than the
    default 2; their ids still equal the direct computation's on this smooth boundary."""
    _, ds = refined
    _, wide = run(tmp_path / "wide", {"refine": True, "refine_levels": LEVELS, "chunk_points": 1024,
                                      "refine_max_cell": 8})
    inferred = wide["computed"].values == 0
    assert inferred.sum() > (ds["computed"].values == 0).sum()
    np.testing.assert_array_equal(wide["attractor"].values[inferred], np.asarray(direct["attractor"])[inferred])


def test_without_the_cycle_key_the_wells_would_be_merged(direct, refined):
    """On the coarse lattice of the direct results, cells uniform in regime, period and exponent
    (the deciders of maps that are not over x0, v0) hold points of both wells: those cells would be
    inferred one attractor. The refined map computed points in each of them."""
    spec, ds = refined
    lat = lattice(N, strides(LEVELS)[0])
    pts = direct["points"]
    pick = np.ix_(lat, lat)
    base = uniform_cells({"regime": pts["regime"][pick], "period": pts["period"][pick], "lle": pts["lle"][pick]},
                         {"lle": float(spec.options["refine_lle_tol"])})
    by_id = uniform_cells({"id": np.asarray(direct["attractor"])[pick]}, {})
    fooled = base & ~by_id
    assert fooled.sum() >= 4, int(fooled.sum())
    computed = ds["computed"].values == 1
    for i, j in zip(*np.nonzero(fooled)):
        cell = computed[lat[i]:lat[i + 1] + 1, lat[j]:lat[j + 1] + 1]
        assert cell[1:-1, 1:-1].any(), (i, j)  # refined: points inside the cell computed


def test_metrics_say_which_points_they_are_of(refined, direct):
    spec, ds = refined
    computed = ds["computed"].values == 1
    ids = ds["attractor"].values.astype(int)
    n = ids.size
    for a in range(2):  # every point, computed and inferred
        f = float(np.mean(ids == a))
        assert int(ds["attractor_count"][a]) == int(np.sum(ids == a))
        assert float(ds["attractor_fraction"][a]) == pytest.approx(f, abs=1e-15)
        assert float(ds["attractor_fraction_stderr"][a]) == pytest.approx(math.sqrt(f * (1 - f) / n), rel=1e-12)
        assert float(ds["attractor_fraction"][a]) == pytest.approx(float(np.mean(np.asarray(direct["attractor"]) == a)))
        assert "every point" in ds["attractor_fraction"].attrs["points"]
    assert float(ds["escaped_fraction"]) == pytest.approx(float(np.mean(ids == -1)))
    # the sensitive share and the twins' pair set: the computed points (inferred ones have no twin)
    flags = np.asarray(direct["sensitive"])[computed]
    assert float(ds["sensitive_fraction"]) == pytest.approx(float(flags.mean()))
    assert "computed points only" in ds["sensitive_fraction"].attrs["points"]
    assert int(ds["uncertainty_pairs"][0]) == int(computed.sum())
    assert int(ds["uncertainty_differ"][0]) == int(np.sum(np.asarray(direct["twin_attractor"][0])[computed]
                                                          != np.asarray(direct["attractor"])[computed]))
    robust = ids[computed][flags == 0]
    assert float(ds["attractor_fraction_robust"][0]) == pytest.approx(float(np.mean(robust == 0)))
    text, _ = spec.kind_obj.findings(ds)
    assert "2 bounded attractors" in text and f"the {int(computed.sum())} computed points alone" in text


def test_the_same_as_the_unrefined_job_and_whatever_the_chunking(refined, tmp_path):
    from worker.figures import figure

    _, ds = refined
    computed = ds["computed"].values == 1
    _, full = run(tmp_path / "full", {"chunk_points": 1024})
    np.testing.assert_array_equal(ds["attractor"].values, full["attractor"].values)  # computed and inferred
    np.testing.assert_array_equal(ds["sensitive"].values[computed], full["sensitive"].values[computed])
    for name in ("attractor_period", "attractor_count", "attractor_fraction", "escaped_fraction", "basin_entropy"):
        np.testing.assert_array_equal(ds[name].values, full[name].values, err_msg=name)
    for name in ("attractor_x", "attractor_v"):  # another member may represent it (fewer were computed): one cycle
        np.testing.assert_allclose(ds[name].values, full[name].values, rtol=0, atol=1e-9, err_msg=name)
    _, other = run(tmp_path / "other", {"refine": True, "refine_levels": LEVELS, "chunk_points": 4096})
    for name in ds.data_vars:
        np.testing.assert_array_equal(other[name].values, ds[name].values, err_msg=name)
    titles = [ax.get_title() for ax in figure(ds).axes]
    assert any(t.startswith("attractors (2)") for t in titles) and "how each point is known" in titles


def test_a_stencil_holding_a_never_value_is_never_uniform():
    rng = np.random.default_rng(3)
    regime = np.ones((6, 7))
    regime[rng.random((6, 7)) < 0.1] = 3
    got = uniform_cells({"regime": regime}, {}, {"regime": (2, 3, 5)})
    for i in range(5):
        for j in range(6):
            stencil = regime[max(0, i - 1):i + 3, max(0, j - 1):j + 3]
            assert got[i, j] == (not (stencil == 3).any()), (i, j)
    # an all-chaotic stencil agrees in regime, and is refined all the same
    assert not uniform_cells({"regime": np.full((4, 4), 3.0)}, {}, {"regime": (3,)}).any()


#: Fig. 1's parameters in the double well at F = 0.47 (tests/test_settle.py: bounded chaos), with escape.
CHAOS = {"eps": 1.0, "alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.5, "lambda": 1.0, "Omega": 1.0,
         "gamma": -1.0, "F": 0.47}


@pytest.mark.slow
def test_a_chaotic_attractor_is_computed_wherever_it_is_reached(tmp_path):
    """A chaotic attractor beside escape (33 x 33, 3 levels, twins off to halve the work): its
    points' exponents agree within refine_lle_tol, so regime, period and exponent call some coarse
    cells inside its basin uniform, but no single point's key can name an aperiodic attractor:
    every chaotic point is computed, and every id, computed or inferred, equals the direct
    computation's (the whole grid simulated and identified at once)."""
    n = 33
    axes = {"x0": {"start": -1.5, "stop": 1.5, "num": n}, "v0": {"start": -1.0, "stop": 1.0, "num": n}}
    x0, v0 = np.meshgrid(np.linspace(-1.5, 1.5, n), np.linspace(-1.0, 1.0, n), indexing="ij")
    opts = rk.ScanOptions(samples=1)
    pts = rk.simulate(dict(CHAOS, x0=x0, v0=v0), opts)
    want = rk.identify(pts, opts)[0][0]
    chaotic = pts["regime"] == rk.Regime.CHAOTIC
    assert chaotic.mean() > 0.3 and set(np.unique(want)) >= {-1, 0}
    lat = lattice(n, strides(3)[0])
    pick = np.ix_(lat, lat)
    base = uniform_cells({"regime": pts["regime"][pick], "period": pts["period"][pick], "lle": pts["lle"][pick]},
                         {"lle": 0.01})
    inside = base & (pts["regime"][pick][:-1, :-1] == rk.Regime.CHAOTIC)
    assert inside.any()  # the deciders of other maps would infer these cells
    root = tmp_path / "chaos"
    # refine_check off: this is about the deciders alone (with it, this 33 x 33 map's few uniform
    # cells have their centres computed too, and every point is: tests/test_refinement.py checks it)
    spec = ScanSpec.parse("basin", {"params": CHAOS, "axes": axes, "options": {
        "refine": True, "refine_levels": 3, "chunk_points": 300, "sensitivity": False, "refine_check": False}})
    store = JobStore(str(root), "j")
    store.write_template(build_template(spec, "j"))
    for task in plan(spec).order:
        assert tasks.run_chunk({"root": str(root), "job_id": "j", "spec": spec.dumps(), "chunk": task})["status"] == "done"
    ds = store.open_dataset().load()
    computed = ds["computed"].values == 1
    assert computed[chaotic].all() and not computed.all()
    np.testing.assert_array_equal(ds["attractor"].values, want)
    for i, j in zip(*np.nonzero(inside)):
        assert computed[lat[i]:lat[i + 1] + 1, lat[j]:lat[j + 1] + 1].all(), (i, j)
