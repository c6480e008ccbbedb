"""Must show 3: the service killed (SIGKILL) mid-job and started again resumes the job, computes
only the chunks not done, and ends with a result identical to an uninterrupted run; no chunk
is computed twice (the ledger's per-chunk computation counts and the store's chunk records,
one per computation, prove it)."""

from __future__ import annotations

import json
import time
import warnings

import httpx
import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk
from conftest import submit, wait_job
from service.ledger import Ledger
from worker.store import JobStore

pytestmark = pytest.mark.timeout(400)

INPUTS = {
    "params": {"Omega": 1.0},
    "axes": {"F": {"start": 0.0, "stop": 2.0, "num": 120}},
    # default integration options, about 30 ms a point: 30 chunks of 0.12 s, seconds on 2 workers
    "options": {"chunk_points": 4},
}


def open_http(url, job_id):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()


def test_killed_service_resumes_without_recomputing(server_factory, tmp_path):
    data = tmp_path / "shared-data"
    first = server_factory(data)
    job_id = submit(first.url, "lyapunov", INPUTS)
    n_chunks = httpx.get(f"{first.url}/jobs/{job_id}").json()["chunks"]
    # 30 chunks, and one check task pooling the checked points (one step count, fewer than 64)
    assert 0 < rk.check_selection({"Omega": 1.0, "F": np.linspace(0.0, 2.0, 120)}, {"samples": 1}).sum() < 64
    assert n_chunks == 30 + 1

    # let a good part of the job finish, then kill the service (and so its workers) hard
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        info = httpx.get(f"{first.url}/jobs/{job_id}").json()
        if info["chunksDone"] >= 8:
            break
        time.sleep(0.05)
    first.kill()
    killed_at = time.time()
    ledger = Ledger(data / "ledger.sqlite")
    before = {row["chunk"]: row for row in ledger.chunk_rows(job_id)}
    assert 8 <= len(before) < n_chunks, f"{len(before)} chunks were done at the kill"
    assert ledger.get(job_id).status == "running"
    ledger.close()

    second = server_factory(data)
    info = wait_job(second.url, job_id, timeout=240)
    assert info["status"] == "successful", info
    assert "resuming job " + job_id in second.log_text()

    # the same request, uninterrupted, on the restarted service (fresh: not served from the
    # resumed job's stored result, service/result_cache.py)
    clean = submit(second.url, "lyapunov", {**INPUTS, "options": {**INPUTS["options"], "fresh": True}})
    assert wait_job(second.url, clean, timeout=240)["status"] == "successful"
    resumed, reference = open_http(second.url, job_id), open_http(second.url, clean)
    xr.testing.assert_identical(resumed.drop_attrs(deep=False), reference.drop_attrs(deep=False))
    request = json.loads(reference.attrs["request"])
    del request["inputs"]["options"]["fresh"]
    assert json.loads(resumed.attrs["request"]) == request

    # no chunk computed twice: one computation per chunk in the ledger and in the store
    ledger = Ledger(data / "ledger.sqlite")
    rows = {row["chunk"]: row for row in ledger.chunk_rows(job_id)}
    assert sorted(rows) == list(range(n_chunks))
    assert all(row["computations"] == 1 for row in rows.values()), rows
    records = JobStore(str(data.resolve() / "jobs"), job_id).chunk_records()
    assert sorted(records) == list(range(n_chunks))
    assert all(len(r) == 1 for r in records.values()), {c: len(r) for c, r in records.items() if len(r) != 1}
    # chunks done before the kill kept their first (and only) computation
    for chunk, row in before.items():
        assert records[chunk][0]["run"] == row["record"]["run"]
        assert records[chunk][0]["finished"] <= killed_at
    # the rest were computed after the restart, by the new service's workers
    after = [records[c][0] for c in rows if c not in before]
    assert after and all(r["started"] > killed_at - 1.0 or r["finished"] <= killed_at for r in after)
    ledger.close()
