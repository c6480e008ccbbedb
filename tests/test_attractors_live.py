"""Issue 15, must show 2, through the service: a basin with two coexisting bounded attractors.

The case (as tests/test_attractors.py): a symmetric double-well Duffing with Rayleigh damping
(gamma = -1, mu = 0.25, beta = k1 = k2 = alpha = 0), forced at F = 0.1, Omega = 1.2, half its
Melnikov threshold: a period-1 orbit in each well coexists with escape, behind smooth
boundaries. A basin job over a 20 x 20 grid runs at default settings (adaptive durations,
every point with its sensitivity twin) with two chunk sizes on a 2-worker server and once on a
1-worker server. Each attractor's cycle is confirmed by Newton shooting on scipy's DOP853 period
map, and sampled points' fates by DOP853 trajectories; the fractions come with their standard
errors, and ids, catalogue and every per-point variable are identical between the three jobs and
bit-identical to the kernels called on the whole grid at once.
"""

from __future__ import annotations

import math
import warnings

import httpx
import numpy as np
import pytest
import xarray as xr
from scipy.integrate import solve_ivp

import rayduff_kernels as rk

import double_well_dop853 as dw
from conftest import run_job, starts

pytestmark = pytest.mark.timeout(600)

WELLS = {**dw.WELLS, "F": 0.1}
T = dw.T
rhs = dw.rhs(WELLS["F"])  # DOP853's reference vector field
AXES = {"x0": {"start": -1.5, "stop": 1.5, "num": 20}, "v0": {"start": -0.8, "stop": 0.8, "num": 20}}
PER_POINT = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")
CATALOGUE = ("attractor_kind", "attractor_period", "attractor_x", "attractor_v", "attractor_lle", "attractor_lle2",
             "attractor_count", "attractor_fraction", "attractor_fraction_stderr", "attractor_fraction_robust",
             "attractor_fraction_robust_stderr", "attractors_found", "escaped_fraction", "sensitive_fraction",
             "basin_entropy", "boundary_basin_entropy", "uncertainty_differ")








def open_http(url, job_id):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr", mask_and_scale=False).load()


def basin(url, chunk_points):
    job = run_job(url, "basin", {"params": WELLS, "axes": AXES, "options": {"chunk_points": chunk_points}}, timeout=480)
    info = httpx.get(f"{url}/jobs/{job}").json()
    return job, info, open_http(url, job)


@pytest.fixture(scope="module")
@starts("live")
def jobs(live_server, tmp_path_factory):
    """The same basin: chunks of 64 and 192 points on the 2-worker server, 64 on a 1-worker one."""
    from conftest import ServerProcess

    out = {"2 workers, 64": basin(live_server, 64), "2 workers, 192": basin(live_server, 192)}
    one = ServerProcess(tmp_path_factory.mktemp("one-worker") / "data", workers=1).start()
    try:
        out["1 worker, 64"] = basin(one.url, 64)
        png = httpx.get(f"{one.url}/jobs/{out['1 worker, 64'][0]}/plot.png", timeout=120)
        assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        one.stop()
    return out


def test_ids_and_results_agree_whatever_the_chunking_and_workers(jobs):
    (_, info_a, a), (_, info_b, b), (_, _, c) = jobs.values()
    assert info_a["chunks"] != info_b["chunks"]  # two chunkings (chunk tasks + check task + merge)
    for other in (b, c):
        np.testing.assert_array_equal(other["attractor"].values, a["attractor"].values)
        np.testing.assert_array_equal(other["sensitive"].values, a["sensitive"].values)
        for name in PER_POINT + CATALOGUE:
            np.testing.assert_array_equal(other[name].values, a[name].values, err_msg=name)
    # every point bit-identical to the kernels run on the whole grid at once (other lanes,
    # batches and durations than in any chunk)
    x0, v0 = np.meshgrid(np.linspace(-1.5, 1.5, 20), np.linspace(-0.8, 0.8, 20), indexing="ij")
    direct = rk.simulate(dict(WELLS, x0=x0, v0=v0), rk.ScanOptions(samples=1))
    assert np.unique(direct["periods_run"]).size > 10  # durations differ within every chunk
    for name in PER_POINT:
        np.testing.assert_array_equal(a[name].values, direct[name], err_msg=name)


def test_two_coexisting_attractors_confirmed_by_dop853(jobs):
    _, _, ds = jobs["2 workers, 64"]
    ids = ds["attractor"].values
    found = int(ds["attractors_found"])
    assert found == 2
    kind = ds["attractor_kind"].values[:found]
    assert list(kind) == [rk.Regime.PERIODIC] * 2 and list(ds["attractor_period"].values[:found]) == [1, 1]
    cycles = []
    tol = rk.ScanOptions().check_sample_tol
    for a in range(found):
        rep = np.array([ds["attractor_x"].values[a, 0], ds["attractor_v"].values[a, 0]])
        z, mu = dw.cycle_point(WELLS["F"], rep, iterations=8)
        assert np.all(np.abs(mu) < 1)  # attracting
        assert np.abs(rep - z).max() < tol * (1 + np.abs(z).max())
        assert abs(float(ds["attractor_lle"].values[a]) - math.log(np.abs(mu).max()) / T) < 1e-4
        cycles.append(z)
    assert cycles[0][0] * cycles[1][0] < 0  # one attractor in each well
    # sampled points' fates: DOP853 trajectories end on the cycle of their id, or escape
    x0, v0 = np.meshgrid(ds["x0"].values, ds["v0"].values, indexing="ij")
    rng = np.random.default_rng(5)
    picks = list(rng.choice(np.flatnonzero(ids.ravel() >= 0), 6, replace=False))
    picks += list(rng.choice(np.flatnonzero(ids.ravel() == rk.ESCAPED_ID), 2, replace=False))

    def escape(t, y):
        return max(abs(y[0]), abs(y[1])) - 1e5

    escape.terminal = True
    for i in picks:
        y0 = [x0.ravel()[i], v0.ravel()[i]]
        s = solve_ivp(rhs, (0, 300 * T), y0, method="DOP853", rtol=1e-10, atol=1e-12, events=escape,
                      t_eval=[300 * T])
        if ids.ravel()[i] == rk.ESCAPED_ID:
            assert s.status == 1, y0
        else:
            assert s.status == 0, y0
            assert np.abs(s.y[:, -1] - cycles[ids.ravel()[i]]).max() < 1e-3, y0


def test_fractions_with_standard_errors(jobs):
    _, _, ds = jobs["2 workers, 64"]
    ids = ds["attractor"].values
    n = ids.size
    found = int(ds["attractors_found"])
    total = 0.0
    for a in range(found):
        f = float(np.mean(ids == a))
        assert int(ds["attractor_count"].values[a]) == int(np.sum(ids == a))
        assert float(ds["attractor_fraction"].values[a]) == pytest.approx(f, abs=1e-15)
        assert float(ds["attractor_fraction_stderr"].values[a]) == pytest.approx(math.sqrt(f * (1 - f) / n), rel=1e-12)
        assert 0.2 < f < 0.7  # both wells hold a good share of the grid
        total += f
    assert total + float(ds["escaped_fraction"]) + float(ds["unsettled_fraction"]) == pytest.approx(1.0)
    # the boundary is smooth: no twin reaches another outcome, so with and without flagged points agree
    sensitive = ds["sensitive"].values
    assert set(np.unique(sensitive)) <= {0, 1}
    robust = ids[sensitive == 0]
    for a in range(found):
        assert float(ds["attractor_fraction_robust"].values[a]) == pytest.approx(float(np.mean(robust == a)))


def test_a_refined_basin_through_the_service_gets_the_same_ids(jobs, live_server):
    """The same basin refined (3 levels, 4 chunks: 12 level tasks, then the merge, on 2 workers):
    every point's id equals the unrefined job's, computed or inferred; computed points keep their
    per-point variables and flags, inferred ones read not_checked."""
    _, _, a = jobs["2 workers, 64"]
    job = run_job(live_server, "basin", {"params": WELLS, "axes": AXES, "options": {
        "refine": True, "refine_levels": 3, "chunk_points": 100}}, timeout=480)
    info = httpx.get(f"{live_server}/jobs/{job}").json()
    assert info["status"] == "successful" and info["level"] == info["levels"] == 3, info
    ds = open_http(live_server, job)
    computed, inferred = ds["computed"].values == 1, ds["computed"].values == 0
    assert (computed | inferred).all() and inferred.any()
    np.testing.assert_array_equal(ds["attractor"].values, a["attractor"].values)
    np.testing.assert_array_equal(ds["sensitive"].values[computed], a["sensitive"].values[computed])
    assert (ds["sensitive"].values[inferred] == -1).all()
    for name in PER_POINT:
        np.testing.assert_array_equal(ds[name].values[computed], a[name].values[computed], err_msg=name)
    assert int(ds["attractors_found"]) == int(a["attractors_found"])
    np.testing.assert_array_equal(ds["attractor_count"].values, a["attractor_count"].values)
