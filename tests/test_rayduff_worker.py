"""``rayduff worker SCHEDULER`` (issue 24): from a process environment of its own it joins a running
service's scheduler, gets the service's plugins from it and takes the job's tasks (every chunk
record names it); a worker whose code hash differs from the service's is refused with one line
naming both hashes, exits 1 and never joins.

The service runs at ``--cluster ADDRESS`` of a bare scheduler (no worker of its own), so every
task the job runs is the joining worker's. The other code is real: a copy of the ``worker``
package with one line more, first on that worker's ``PYTHONPATH`` (no switch of ours fakes it).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import httpx
import pytest

from conftest import REPO, submit, wait_job
from faults_cluster import INPUTS, LocalProcesses, assert_equals_direct, wait_for
from service.result_cache import code_hash
from worker.store import JobStore

pytestmark = pytest.mark.timeout(400)


def own_environment(tmp_path, pythonpath: str) -> dict[str, str]:
    """A worker host's environment: no RAYDUFF_* nor DASK_* of this one, its own home and PYTHONPATH."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("RAYDUFF_", "DASK_", "PYTHONPATH"))}
    home = tmp_path / "home"
    home.mkdir(exist_ok=True)
    return {**env, "HOME": str(home), "PYTHONPATH": pythonpath}


def test_rayduff_worker_joins_takes_the_tasks_and_other_code_is_refused(server_factory, tmp_path):
    cluster = LocalProcesses(tmp_path / "cluster")
    try:
        cluster.start_scheduler()
        data = tmp_path / "data"
        # up once /health answers: the service has connected and published its code hash (no worker yet: 503)
        server = server_factory(data, args=["--cluster", cluster.address], up=(200, 503))

        # another code: the worker package with one line more
        other = tmp_path / "other"
        shutil.copytree(REPO / "worker", other / "worker", ignore=shutil.ignore_patterns("__pycache__"))
        with open(other / "worker" / "__init__.py", "a") as f:
            f.write("# another version of the computing code\n")
        refused = subprocess.run([sys.executable, "-m", "rayduff.cli", "worker", cluster.address, "--host", "127.0.0.1"],
                                 cwd=tmp_path, env=own_environment(tmp_path, f"{other}{os.pathsep}{REPO}"),
                                 capture_output=True, text=True, timeout=120)
        assert refused.returncode == 1, refused.stderr
        ours = code_hash()
        line = refused.stderr.strip().splitlines()[-1]
        theirs = re.search(r"code hash ([0-9a-f]{64}) differs from the service's ([0-9a-f]{64})", line)
        assert theirs and theirs[2] == ours and theirs[1] != ours, line
        assert line.startswith("rayduff worker: ") and "refusing to take tasks" in line
        assert cluster.n_workers() == 0

        # the same code, another environment: joins, with the service's plugins, and takes every task
        cluster.start_rayduff_worker("remote", own_environment(tmp_path, str(REPO)))
        cluster.wait_workers(1, timeout=120)
        # ok, and the warm-up plugin reached the worker (the tracker hears of a new worker a moment after
        # the scheduler lists it: health can say ok before its warm-up state is in)
        health = wait_for(lambda: (h := httpx.get(f"{server.url}/health").json())["status"] == "ok"
                          and len(h["worker_addresses"]) == 1
                          and h["warmup"].get(h["worker_addresses"][0], {}).get("state", "unknown") != "unknown"
                          and h, 120, "health with the worker's warm-up state")
        (address,) = health["worker_addresses"]
        job_id = submit(server.url, "lyapunov", INPUTS)
        info = wait_job(server.url, job_id, timeout=300)
        assert info["status"] == "successful", info
        records = JobStore(str(data.resolve() / "jobs"), job_id).chunk_records()
        assert records and {r[0]["worker"] for r in records.values()} == {address}
        assert_equals_direct(server.url, job_id)
        assert "is the service's; joining" in cluster.log("remote")
    finally:
        cluster.close()
