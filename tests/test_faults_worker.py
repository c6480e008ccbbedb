"""Fault: a dask worker process killed (SIGKILL) mid-job. The service runs against an external
scheduler with two ``dask worker`` processes (no nanny: the killed worker stays dead); the
scheduler moves the lost worker's tasks to the other one, the job completes, and its result
equals the kernels called directly; every chunk is recorded exactly once."""

from __future__ import annotations

import httpx
import pytest

from conftest import wait_job
from faults_cluster import assert_each_chunk_once, assert_equals_direct, start_job_on_cluster, wait_for

pytestmark = pytest.mark.timeout(300)


def test_worker_killed_mid_job(server_factory, tmp_path):
    cluster, server, data, job_id, store = start_job_on_cluster(server_factory, tmp_path)
    url = server.url
    try:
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

        # nothing lost or altered, every chunk recorded exactly once; the survivor did the rest
        assert_equals_direct(url, job_id)
        records = assert_each_chunk_once(store, data, job_id)
        workers = [r[0]["worker"] for r in records.values()]
        assert len(set(workers)) == 2 and done_at_kill < 16
    finally:
        cluster.close()
