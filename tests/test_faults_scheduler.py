"""Fault: the dask scheduler killed (SIGKILL) mid-job and started again at the same address.

Its workers exit with it (distributed closes a worker whose scheduler connection breaks), so
new ones are started too, as an orchestrator's restart policy would. Meanwhile the API keeps
answering (the job still running, /health degraded); then the service's dask client
reconnects, the executor resubmits every chunk not recorded done, and the job completes
equal to the kernels called directly, each chunk recorded exactly once."""

from __future__ import annotations

import time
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
INPUTS = {"axes": {"F": {"start": 0.0, "stop": 2.0, "num": N}}, "options": {"chunk_points": 16}}  # 16 chunks
COMPARED = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")


def test_scheduler_restarted_mid_job(server_factory, tmp_path):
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
        wait_for(lambda: len(store.chunk_records()) >= 3, 120, "3 chunks done")

        cluster.kill(cluster.scheduler)
        for name in ("w1", "w2"):  # the workers close once their scheduler is gone
            cluster.workers[name].wait(timeout=60)
        done_while_down = len(store.chunk_records())
        assert done_while_down < 16

        # the API answers while there is no scheduler
        t0 = time.monotonic()
        info = httpx.get(f"{url}/jobs/{job_id}", timeout=10).json()
        assert info["status"] == "running" and time.monotonic() - t0 < 2.0, info
        assert httpx.get(f"{url}/health", timeout=10).status_code == 503

        # the scheduler comes back at the same address, with new workers
        cluster.start_scheduler()
        for name in ("w3", "w4"):
            cluster.start_worker(name)

        info = wait_job(url, job_id, timeout=180)
        assert info["status"] == "successful", (info, server.log_text()[-3000:])
        wait_for(lambda: httpx.get(f"{url}/health").status_code == 200, 30, "health ok again")
        assert "resubmitting" in server.log_text()

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()
        direct = direct_lyapunov(np.linspace(0.0, 2.0, N))
        for name in COMPARED:
            np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)

        records = store.chunk_records()
        assert sorted(records) == list(range(16))
        assert all(len(r) == 1 for r in records.values()), {c: len(r) for c, r in records.items()}
        assert {r[0]["worker"] for r in records.values()} & set(httpx.get(f"{url}/health").json()["worker_addresses"])
        ledger = Ledger(data / "ledger.sqlite")
        assert all(row["computations"] == 1 for row in ledger.chunk_rows(job_id))
        ledger.close()

        # and the service takes new jobs on the new scheduler
        small = {"axes": {"F": {"values": [0.5, 1.5]}}, "options": {"transient_periods": 20, "periods": 30}}
        other = submit(url, "lyapunov", small)
        assert wait_job(url, other, timeout=60)["status"] == "successful"
    finally:
        cluster.close()
