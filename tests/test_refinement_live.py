"""Must show 2 of issue 17: the store of a running refined job reads as a valid coarser map at every stage.

A server whose workers hold chosen tasks back (tests/hold_chunks.py; a level of a refined map is
a stage task, a task number like any other) runs the refined Lyapunov map of
tests/damping_map.py (regime boundary the line mu + k1 = 0, known in closed form), holding
the level-1 and level-2 tasks of the chunk the boundary crosses in the middle of the map, each
until the test releases it. At each
hold, once every task not waiting on a held one is done, the job reports the levels done
(``level`` of ``levels`` in its status) and its store is read over HTTP with xarray:

* every point the store says is computed equals ``rayduff_kernels.simulate`` there, bit for bit;
* every point it says is inferred is on the side of the line its label says, its exponent the
  closed form's, its half-step check "not checked";
* every point not known yet reads missing in every variable (the reserved fill value as stored),
  none as a value it does not have;
* the lattice of every level done is whole, and a point once known keeps its values;
* the plot of the running job is served, as the level it shows (``Rayduff-Level``), while its
  results are not ready.

Then the finished store: every point known, the computed fraction in its attributes.
"""

from __future__ import annotations

import time
import warnings

import httpx
import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk

import damping_map as M
from conftest import submit, wait_job
from hold_chunks import held_log, server_env
from worker.lattice import lattice, strides
from worker.planning import plan
from worker.spec import ScanSpec

pytestmark = pytest.mark.timeout(420)  # budget: one server start (~20-60 s here) and a job of 75 small tasks

N, LEVELS = 41, 3
# 5 x 5 chunks of 9 x 9 points, 3 levels: 75 tasks. The exponent's tolerance above its range here (the
# regime decides, as in tests/test_refinement.py, which says why)
INPUTS = M.inputs(N, LEVELS, chunk_points=100, refine_lle_tol=10.0)
VARIABLES = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")


def open_http(url: str, job_id: str, **kw) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr", **kw).load()


def blocked_by(the_plan, held: set[int]) -> set[int]:
    """The held tasks and every task that waits on one of them, directly or not."""
    out = set(held)
    for task in range(the_plan.n_tasks):  # dependencies always come earlier in task order
        if set(the_plan.depends_on(task)) & out:
            out.add(task)
    return out


def check_stage(ds: xr.Dataset, raw: xr.Dataset, direct: dict, levels_done: int, before: xr.Dataset | None) -> None:
    flags = ds["computed"].values
    computed, inferred, unknown = flags == 1, flags == 0, np.isnan(flags)
    assert computed.any() and (computed | inferred | unknown).all()
    for name in VARIABLES:  # computed: the kernels, bit for bit
        np.testing.assert_array_equal(ds[name].values[computed], direct[name][computed], err_msg=name)
    regime = ds["regime"].values
    assert np.array_equal(regime[inferred] == M.GROWTH_LABEL, M.growth_side(ds)[inferred])  # the right side of the line
    assert np.abs(ds["lle"].values[inferred] - M.exponent(ds)[inferred]).max(initial=0.0) < M.WINDOW_ERROR
    assert (ds["resolved"].values[inferred] == -1).all()
    for name in (*VARIABLES, "computed"):  # not known: missing everywhere, never a value
        assert np.isnan(ds[name].values[unknown]).all(), name
        if np.dtype(raw[name].dtype).kind == "i":
            assert (raw[name].values[unknown] == np.iinfo(raw[name].dtype).min).all(), name
    s = strides(LEVELS)[levels_done - 1]  # the lattice of the last level done: whole
    assert not unknown[np.ix_(lattice(N, s), lattice(N, s))].any()
    if before is not None:  # known points keep their values
        kept = ~np.isnan(before["computed"].values)
        assert (~unknown[kept]).all()
        for name in (*VARIABLES, "computed"):
            np.testing.assert_array_equal(ds[name].values[kept], before[name].values[kept], err_msg=name)


def test_a_running_refined_map_reads_as_a_valid_coarser_map(server_factory, tmp_path):
    the_plan = plan(ScanSpec.parse("lyapunov", INPUTS))
    assert [len(level) for level in the_plan.levels] == [25, 25, 25]
    centre = 12  # chunk (2, 2) of the 5 x 5: the boundary mu + k1 = -0.02 crosses it (index i + j = 39.5)
    held = {1: the_plan.levels[1][centre], 2: the_plan.levels[2][centre]}  # its tasks of levels 1 and 2
    release, log = tmp_path / "release", tmp_path / "held.log"
    server = server_factory(env=server_env(held.values(), release, log))
    url = server.url
    spec = ScanSpec.parse("lyapunov", INPUTS)
    mu, k1 = np.meshgrid(spec.axes["mu"], spec.axes["k1"], indexing="ij")
    direct = rk.simulate({**M.PARAMS, "mu": mu, "k1": k1}, spec.scan_options, tangents=2)
    try:
        job_id = submit(url, "lyapunov", INPUTS)
        before = None
        for level, task in held.items():
            waiting = blocked_by(the_plan, {t for k, t in held.items() if k >= level})
            deadline = time.monotonic() + 240
            while True:  # every task not waiting on a held one done, the held one held
                info = wait_job(url, job_id, timeout=240, until=("running", "successful", "failed"))
                assert info["status"] == "running", info
                if info["chunksDone"] == the_plan.n_tasks - len(waiting) and (job_id, task) in held_log(log):
                    break
                assert time.monotonic() < deadline, info
                time.sleep(0.2)
            assert info["level"] == level and info["levels"] == LEVELS, info
            ds, raw = open_http(url, job_id), open_http(url, job_id, mask_and_scale=False)
            assert ds.attrs["job_status"] == "running"
            check_stage(ds, raw, direct, level, before)
            assert np.isnan(ds["computed"].values).any()  # still partly unknown
            png = httpx.get(f"{url}/jobs/{job_id}/plot.png", timeout=60)
            assert png.status_code == 200 and png.content[:4] == b"\x89PNG", png.text[:300]
            assert png.headers["rayduff-level"] == f"{level}/{LEVELS}" and png.headers["cache-control"] == "no-store"
            assert httpx.get(f"{url}/jobs/{job_id}/results").status_code == 404  # results: not ready
            before = ds
            (tmp_path / f"release.{task}").write_text("go\n")
    finally:
        release.write_text("go\n")
    info = wait_job(url, job_id, timeout=240)
    assert info["status"] == "successful" and info["level"] == info["levels"] == LEVELS, info
    ds, raw = open_http(url, job_id), open_http(url, job_id, mask_and_scale=False)
    check_stage(ds, raw, direct, LEVELS, before)
    flags = ds["computed"].values
    assert not np.isnan(flags).any() and (flags == 0).any()
    assert ds.attrs["refine_computed_points"] == int((flags == 1).sum())
    assert ds.attrs["refine_computed_fraction"] == pytest.approx(float((flags == 1).mean()))
    assert ds.attrs["refine_computed_fraction"] < 0.9
