"""Fault: the dask scheduler killed (SIGKILL) mid-job and started again at the same address.

Its workers exit with it (distributed closes a worker whose scheduler connection breaks), so
new ones are started too, as an orchestrator's restart policy would. Meanwhile the API keeps
answering (the job still running, /health degraded); then the service's dask client
reconnects, the executor resubmits every chunk not recorded done, and the job completes
equal to the kernels called directly, each chunk recorded exactly once."""

from __future__ import annotations

import time

import httpx
import pytest

from conftest import submit, wait_job
from faults_cluster import assert_each_chunk_once, assert_equals_direct, start_job_on_cluster, wait_for

pytestmark = pytest.mark.timeout(300)


def test_scheduler_restarted_mid_job(server_factory, tmp_path):
    cluster, server, data, job_id, store = start_job_on_cluster(server_factory, tmp_path)
    url = server.url
    try:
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

        assert_equals_direct(url, job_id)
        records = assert_each_chunk_once(store, data, job_id)
        assert {r[0]["worker"] for r in records.values()} & set(httpx.get(f"{url}/health").json()["worker_addresses"])

        # and the service takes new jobs on the new scheduler
        small = {"axes": {"F": {"values": [0.5, 1.5]}}, "options": {"transient_periods": 20, "periods": 30}}
        other = submit(url, "lyapunov", small)
        assert wait_job(url, other, timeout=60)["status"] == "successful"
    finally:
        cluster.close()
