"""Must show 3 of issue 13: a running job's store, read over HTTP, cannot be mistaken for a result.

A server whose workers hold chunk 1 of every job back (tests/hold_chunks.py, a dask worker
preload named in the server's environment) runs a Lyapunov map, an amplitude family and a set
of trajectories. Once every other task of each job is done, ``xr.open_zarr(url)`` (xarray's
defaults) reads every point of the held chunk as missing (NaN) in every variable, none as a
regime or flag, the store's attributes say ``running``, and ``Job.dataset()`` refuses unless
``partial=True``. Then the chunks are released, and the finished stores read complete and equal
to the kernels called directly.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk
from rayduff_kernels import ScanOptions
from rayduff_kernels.types import fill_value

from conftest import submit, wait_job
from hold_chunks import held_log, server_env
from rayduff import Client, JobNotFinished

pytestmark = pytest.mark.timeout(420)  # budget: one server start (~20-60 s here) and three small jobs

HELD = 1  # the chunk held back in every job
SIM = {"transient_periods": 30, "periods": 40, "warmup_periods": 5}
JOBS = {
    # 4 x 6 points in chunks of one alpha value (the last axis is filled first): 4 chunks, and the
    # pooled check task(s) of the half-step check
    "lyapunov": {"params": {"Omega": 1.2}, "axes": {"alpha": {"values": [0.0, 0.2, 0.4, 0.6]},
                                                    "F": {"start": 0.0, "stop": 2.0, "num": 6}},
                 "options": {**SIM, "chunk_points": 6}},
    # one whole curve per chunk: 2 chunks (alpha 0.1 computed, alpha 0.3 held)
    "amplitude": {"params": {"F": 0.5}, "axes": {"Omega": {"start": 0.6, "stop": 1.6, "num": 5},
                                                 "alpha": {"values": [0.1, 0.3]}},
                  "options": {"hb_steps_per_period": 64, "sweep_transient_periods": 20, "sweep_average_periods": 10,
                              "chunk_points": 5}},
    # 3 cases, one per chunk
    "trajectory": {"params": {"Omega": 1.1}, "axes": {"F": {"values": [0.3, 1.0, 2.5]}},
                   "options": {"transient_periods": 10, "periods": 3, "points_per_period": 8, "chunk_points": 1}},
}


def open_http(url: str, job_id: str, **kw) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr", **kw).load()


def held_mask(kind: str, var: xr.DataArray) -> np.ndarray:
    """True over ``var``'s points that belong to chunk HELD of the job's plan."""
    from worker.planning import plan
    from worker.spec import ScanSpec

    block = plan(ScanSpec.parse(kind, JOBS[kind])).block(HELD)
    mask = np.zeros(var.shape, bool)
    mask[tuple(block.get(d, slice(None)) for d in var.dims)] = True
    return mask


def direct(kind: str) -> dict[str, np.ndarray]:
    """The kernels called directly on each job's whole grid, as the stored variables."""
    inputs = JOBS[kind]
    if kind == "lyapunov":  # (alpha, F), as the axes are given
        alpha, F = np.meshgrid([0.0, 0.2, 0.4, 0.6], np.linspace(0.0, 2.0, 6), indexing="ij")
        return rk.simulate({**inputs["params"], "F": F, "alpha": alpha}, ScanOptions(**SIM, samples=1), tangents=2)
    if kind == "amplitude":
        omega = np.linspace(0.6, 1.6, 5)
        out: dict[str, list] = {}
        for alpha in (0.1, 0.3):
            params = {"F": 0.5, "alpha": alpha}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                hb = rk.harmonic_balance(params, "Omega", omega, max_branches=8, steps_per_period=64)
            sw = rk.amplitude_sweep(params, "Omega", omega, ScanOptions(), transient_periods=20, average_periods=10)
            for name in ("A", "xi", "phase", "stable", "floquet", "shooting_converged"):
                out.setdefault(name, []).append(hb[name])
            for key in ("up_A", "up_xi", "down_A", "down_xi", "up_escaped", "down_escaped"):
                out.setdefault(f"sweep_{key}", []).append(sw[key])
            out.setdefault("paper_A", []).append(rk.paper_polynomial(params, "Omega", omega, max_roots=10)["A"])
        return {k: np.stack(v, axis=1) for k, v in out.items()}  # (Omega, alpha, ...)
    rows: dict[str, list] = {}
    for F in (0.3, 1.0, 2.5):
        t = rk.trajectory({"Omega": 1.1, "F": F}, ScanOptions(transient_periods=10), periods=3, points_per_period=8)
        for name in ("t", "x", "v", "x_strobe", "v_strobe", "escape_time"):
            rows.setdefault(name, []).append(np.asarray(t[name]))
    return {k: np.stack(v, axis=0) for k, v in rows.items()}


def test_running_store_reads_missing_then_complete(server_factory, tmp_path):
    release, log = tmp_path / "release", tmp_path / "held.log"
    server = server_factory(env=server_env([HELD], release, log))
    url = server.url
    try:
        jobs = {kind: submit(url, kind, inputs) for kind, inputs in JOBS.items()}
        # wait until each job has every task done but the held chunk, and that one is being held
        deadline = time.monotonic() + 240
        for kind, job_id in jobs.items():
            while True:
                info = wait_job(url, job_id, timeout=240, until=("running", "successful", "failed"))
                assert info["status"] == "running", info
                if info["chunksDone"] == info["chunks"] - 1 and (job_id, HELD) in held_log(log):
                    break
                assert time.monotonic() < deadline, f"{kind}: {info}"
                time.sleep(0.2)
        expected = {kind: direct(kind) for kind in JOBS}

        # ---- while running: over HTTP, with xarray's defaults
        with Client(url) as client:
            for kind, job_id in jobs.items():
                ds = open_http(url, job_id)
                raw = open_http(url, job_id, mask_and_scale=False)
                assert ds.attrs["job_status"] == "running", kind
                for name, var in ds.data_vars.items():
                    held = held_mask(kind, var)
                    assert held.any() and not held.all(), (kind, name)  # one chunk missing, others complete
                    assert np.isnan(var.values[held]).all(), (kind, name)  # every point not computed: missing
                    if np.dtype(raw[name].dtype).kind == "i":  # integers: the reserved value, as stored
                        assert (raw[name].values[held] == fill_value(raw[name].dtype)).all(), (kind, name)
                    # the chunks that are done: the kernels' values
                    np.testing.assert_array_equal(var.values[~held], expected[kind][name][~held],
                                                  err_msg=f"{kind} {name}")
                if "regime" in ds:
                    held = held_mask(kind, ds["regime"])
                    assert not np.isin(ds["regime"].values[held], [0, 1, 2, 3]).any()  # none reads as a regime
                    assert not np.isnan(ds["regime"].values[~held]).any()  # ... and every computed one does
                job = client.job(job_id)
                with pytest.raises(JobNotFinished, match="partial=True"):
                    job.dataset()
                part = job.dataset(partial=True).load()
                xr.testing.assert_identical(part, ds)
    finally:
        release.write_text("go\n")

    # ---- finished: complete, marked so, and equal to the kernels everywhere
    with Client(url) as client:
        for kind, job_id in jobs.items():
            info = client.job(job_id).wait(timeout=240)
            assert info["status"] == "successful"
            ds = open_http(url, job_id)
            assert ds.attrs["job_status"] == "successful" and ds.attrs["job_finished"], kind
            marker = {"lyapunov": "regime", "amplitude": "stable", "trajectory": "t"}[kind]
            assert not np.isnan(ds[marker].values).any(), kind
            for name in ds.data_vars:
                np.testing.assert_array_equal(ds[name].values, expected[kind][name], err_msg=f"{kind} {name}")
            xr.testing.assert_identical(client.job(job_id).dataset().load(), ds)
