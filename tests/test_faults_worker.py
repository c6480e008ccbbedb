"""Fault: a dask worker process killed (SIGKILL) mid-job. The service runs against an external
scheduler with two ``dask worker`` processes (no nanny: the killed worker stays dead); the
scheduler moves the lost worker's tasks to the other one, the job completes, and its result
equals the kernels called directly; every chunk is recorded exactly once."""

from __future__ import annotations

import warnings

import httpx
import numpy as np
import pytest
import xarray as xr

from conftest import submit, wait_job
from faults_cluster import LocalProcesses, direct_lyapunov, wait_for
from service.ledger import Ledger
from worker.store import JobStore

pytestmark = pytest.mark.timeout(300)

N = 256
INPUTS = {"axes": {"F": {"start": 0.0, "stop": 2.0, "num": N}}, "options": {"chunk_points": 16}}  # 16 chunks, ~0.6 s each
COMPARED = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")


def test_worker_killed_mid_job(server_factory, tmp_path):
    cluster = LocalProcesses(tmp_path / "cluster")
    try:
        cluster.start_scheduler()
        for name in ("w1", "w2"):
            cluster.start_worker(name)
        cluster.wait_workers(2)
        data = tmp_path / "data"
        server = server_factory(data, args=["--scheduler", cluster.address])
        url = server.url
        job_id = submit(url, "lyapunov", INPUTS)
        store = JobStore(str(data.resolve() / "jobs"), job_id)

        # wait until both workers have finished a chunk, then kill w1 while it computes its next one
        def both_busy():
            records = store.chunk_records()
            return len({r[0]["worker"] for r in records.values()}) == 2 and len(records) >= 3

        wait_for(both_busy, 120, "both workers computing")
        info = httpx.get(f"{url}/jobs/{job_id}").json()
        assert info["status"] == "running" and info["chunksDone"] < info["chunks"] - 4, info
        cluster.kill(cluster.workers["w1"])
        done_at_kill = len(store.chunk_records())

        info = wait_job(url, job_id, timeout=180)
        assert info["status"] == "successful", info
        assert httpx.get(f"{url}/health").json()["workers"] == 1

        # nothing lost or altered: equal to the kernels called directly on the whole axis
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()
        direct = direct_lyapunov(np.linspace(0.0, 2.0, N))
        for name in COMPARED:
            np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)

        # every chunk recorded exactly once, in the store and in the ledger; the survivor did the rest
        records = store.chunk_records()
        assert sorted(records) == list(range(16))
        assert all(len(r) == 1 for r in records.values()), {c: len(r) for c, r in records.items()}
        workers = [r[0]["worker"] for r in records.values()]
        assert len(set(workers)) == 2 and done_at_kill < 16
        ledger = Ledger(data / "ledger.sqlite")
        rows = ledger.chunk_rows(job_id)
        assert len(rows) == 16 and all(row["computations"] == 1 for row in rows)
        ledger.close()
    finally:
        cluster.close()
