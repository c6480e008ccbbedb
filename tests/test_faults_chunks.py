"""Fault: a chunk task raising. It is retried ``Settings.chunk_retries`` times (default 2); a
chunk that keeps failing fails its job with the error in the job's message, while the other
jobs running beside it are unaffected (their results equal the kernels called directly). A
chunk that fails only its first attempts succeeds on a retry, and its job's result is
unaltered.

Faults are injected by a test-only dask worker preload (tests/fault_inject.py):
chunk K of jobs whose fixed parameter ``x0`` has a marker value raises ``RuntimeError``;
every attempt appends a line to a log file, so the attempts can be counted.
"""

from __future__ import annotations

import warnings

import httpx
import numpy as np
import pytest
import rayduff_kernels as rk
import xarray as xr

import fault_inject
from conftest import submit, wait_job

pytestmark = pytest.mark.timeout(240)

F = {"start": 0.0, "stop": 2.0, "num": 12}
OPTIONS = {"transient_periods": 20, "periods": 30, "chunk_points": 3}  # 4 chunks
ALWAYS, TWICE = 0.0123, 0.0456  # marker values of x0
COMPARED = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")


def direct(**params):
    return rk.simulate({"F": np.linspace(0.0, 2.0, 12), **params},
                       rk.ScanOptions(transient_periods=20, periods=30, samples=1))


def read(url, job_id):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()


def test_failing_chunk_is_retried_then_fails_its_job_only(server_factory, tmp_path):
    always_log, twice_log = tmp_path / "always.log", tmp_path / "twice.log"
    faults = [{"param": "x0", "value": ALWAYS, "chunk": 1, "log": str(always_log)},
              {"param": "x0", "value": TWICE, "chunk": 2, "fail_first": 2, "log": str(twice_log)}]
    server = server_factory(env=fault_inject.server_env(faults))
    url = server.url
    failing = submit(url, "lyapunov", {"params": {"x0": ALWAYS}, "axes": {"F": F}, "options": OPTIONS})
    flaky = submit(url, "lyapunov", {"params": {"x0": TWICE}, "axes": {"F": F}, "options": OPTIONS})
    clean = submit(url, "lyapunov", {"params": {"x0": 0.5}, "axes": {"F": F}, "options": OPTIONS})

    info = wait_job(url, failing, timeout=120)
    assert info["status"] == "failed", info
    assert "chunk 1 failed after 2 retries" in info["message"], info
    assert "RuntimeError: injected fault in chunk 1" in info["message"], info
    assert len(always_log.read_text().splitlines()) == 3  # the first attempt and 2 retries, no more
    # its store says so, and the chunk that never ran reads missing, not as a regime
    ds = read(url, failing)
    assert ds.attrs["job_status"] == "failed" and "injected fault in chunk 1" in ds.attrs["job_message"]
    assert np.isnan(ds["regime"].values[3:6]).all() and np.isnan(ds["period"].values[3:6]).all()

    for job_id, x0 in ((flaky, TWICE), (clean, 0.5)):
        info = wait_job(url, job_id, timeout=120)
        assert info["status"] == "successful", info
        ds, ref = read(url, job_id), direct(x0=x0)
        for name in COMPARED:
            np.testing.assert_array_equal(ds[name].values, ref[name], err_msg=f"{job_id} {name}")
    assert len(twice_log.read_text().splitlines()) == 3  # failed twice, then computed

    # the failed job's results are its failure (OGC /req/core/job-results-failed: a server-side
    # computation error, 500), with its message; the service keeps going
    r = httpx.get(f"{url}/jobs/{failing}/results")
    assert r.status_code == 500 and r.json()["type"] == "urn:rayduff:problem:computation-failed"
    assert "injected fault" in r.json()["detail"]
    again = submit(url, "lyapunov", {"params": {"x0": 0.25}, "axes": {"F": {"values": [1.0]}}, "options": OPTIONS})
    assert wait_job(url, again, timeout=60)["status"] == "successful"


def test_no_retries_when_set_to_zero(server_factory, tmp_path):
    log = tmp_path / "attempts.log"
    faults = {"param": "x0", "value": ALWAYS, "chunk": 0, "log": str(log)}
    server = server_factory(workers=1, args=["--chunk-retries", "0"], env=fault_inject.server_env(faults))
    job_id = submit(server.url, "lyapunov", {"params": {"x0": ALWAYS}, "axes": {"F": F}, "options": OPTIONS})
    info = wait_job(server.url, job_id, timeout=120)
    assert info["status"] == "failed" and "after 0 retries" in info["message"], info
    assert len(log.read_text().splitlines()) == 1
