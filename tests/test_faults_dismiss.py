"""Dismissal while running, and the API while the cluster is saturated.

While a large job keeps both workers busy, status requests answer quickly (each well under
a second; timings belong to benchmarks/load.py, this only guards against the API waiting on
the cluster). Dismissed mid-run, the job writes nothing more: from the moment DELETE
answers, its folder holds only the ``dismissed`` marker (watched for 3 s while the cut-off
tasks stop at their next block), the ledger records no further chunk, and the workers are
free for the next job at once. That holds for a task caught past its last check, too: held
by the test hook between writing its region and recording it, DELETE answers only once it has
ended, and nothing of it is left."""

from __future__ import annotations

import os
import time

import httpx
import pytest

import fault_inject
from conftest import run_job, submit, wait_job
from service.ledger import Ledger

pytestmark = pytest.mark.timeout(240)

# 1600 points in 100 chunks of ~0.5 s (2500 periods of orbits that stay bounded for long):
# about 25 s of work on two workers, dismissed after a few seconds
LARGE = {"params": {"x0": 0.5, "v0": 0.0},
         "axes": {"F": {"start": 0.0, "stop": 0.3, "num": 400}, "alpha": {"start": 0.1, "stop": 0.4, "num": 4}},
         "options": {"chunk_points": 16, "transient_periods": 1000, "periods": 1500, "duration": "fixed"}}
SMALL = {"axes": {"F": {"values": [0.5, 1.0]}}, "options": {"transient_periods": 20, "periods": 30}}


def timed_get(client: httpx.Client, path: str) -> tuple[float, httpx.Response]:
    t0 = time.perf_counter()
    r = client.get(path)
    return time.perf_counter() - t0, r


def test_saturated_cluster_then_dismissal(live_server, live_server_process):
    job_id = submit(live_server, "lyapunov", LARGE)
    folder = live_server_process.data_dir / "jobs" / job_id
    with httpx.Client(base_url=live_server, timeout=10) as client:
        wait_job(live_server, job_id, until=("running",), timeout=60)
        # the cluster is saturated: both workers computing chunks of the large job
        deadline = time.monotonic() + 60
        while client.get(f"/jobs/{job_id}").json()["chunksDone"] < 4 and time.monotonic() < deadline:
            time.sleep(0.1)

        slowest = 0.0
        for i in range(60):  # ~6 s of status requests while it runs
            dt, r = timed_get(client, f"/jobs/{job_id}")
            assert r.status_code == 200 and r.json()["status"] == "running", r.text
            slowest = max(slowest, dt)
            if i % 10 == 0:
                for path in ("/jobs?limit=5", "/health", "/processes/lyapunov"):
                    dt, r = timed_get(client, path)
                    assert r.status_code == 200, (path, r.text)
                    slowest = max(slowest, dt)
            time.sleep(0.1)
        assert slowest < 1.0, f"slowest status request took {slowest:.3f} s"
        info = client.get(f"/jobs/{job_id}").json()
        assert info["status"] == "running" and 4 <= info["chunksDone"] < info["chunks"] - 10, info

        # dismissed mid-run
        r = client.delete(f"/jobs/{job_id}")
        assert r.status_code == 200 and r.json()["status"] == "dismissed"
        done_at_dismissal = r.json()["chunksDone"]
        watch_until = time.monotonic() + 3.0
        while time.monotonic() < watch_until:
            left = sorted(p.name for p in folder.iterdir())
            assert left == ["dismissed"], left  # no result.zarr, no chunk record, at any moment
            time.sleep(0.02)
        info = client.get(f"/jobs/{job_id}").json()
        assert info["status"] == "dismissed" and info["chunksDone"] == done_at_dismissal, info
        assert client.get(f"/jobs/{job_id}/zarr/zarr.json").status_code == 404

    # the ledger recorded no chunk after the dismissal
    ledger = Ledger(live_server_process.data_dir / "ledger.sqlite")
    job = ledger.get(job_id)
    rows = ledger.chunk_rows(job_id)
    assert job.status == "dismissed" and len(rows) == done_at_dismissal
    assert all(row["finished"] <= job.finished for row in rows)
    ledger.close()

    # the workers are free again: a small job runs at once
    t0 = time.monotonic()
    run_job(live_server, "lyapunov", {**SMALL, "options": {**SMALL["options"], "fresh": True}}, timeout=60)
    assert time.monotonic() - t0 < 20


def test_a_task_past_its_last_check_leaves_nothing_once_delete_answers(server_factory, tmp_path):
    log = tmp_path / "pause.log"
    # chunk 0 of the job with x0 = 0.125 sleeps 3 s after writing its region, before its record
    fault = {"param": "x0", "value": 0.125, "chunk": 0, "pause_after_write": 3.0, "log": str(log)}
    server = server_factory(workers=1, env=fault_inject.server_env(fault))
    job_id = submit(server.url, "lyapunov", {"params": {"x0": 0.125}, "axes": {"F": {"values": [0.1, 0.2]}},
                                             "options": {"transient_periods": 20, "periods": 30}})
    deadline = time.monotonic() + 120
    while not (log.exists() and "paused" in log.read_text()) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert "paused" in log.read_text()
    folder = server.data_dir / "jobs" / job_id
    assert "result.zarr" in os.listdir(folder)  # the region is written; its record is not

    t0 = time.monotonic()
    r = httpx.delete(f"{server.url}/jobs/{job_id}", timeout=60)
    waited = time.monotonic() - t0
    assert r.status_code == 200 and r.json()["status"] == "dismissed", r.text
    assert waited > 1.0  # it waited for the paused task (3 s from its pause), not only cancelled
    # from the answer on, at every look (a tight loop: the task's record and its removal were
    # ~1 ms apart): only the marker
    seen = set()
    until = time.monotonic() + 4.0
    while time.monotonic() < until:
        seen.add(tuple(sorted(os.listdir(folder))))
    assert seen == {("dismissed",)}, seen
    ledger = Ledger(server.data_dir / "ledger.sqlite")
    assert ledger.get(job_id).status == "dismissed" and ledger.chunk_rows(job_id) == []
    ledger.close()
