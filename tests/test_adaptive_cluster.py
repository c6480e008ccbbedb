"""An adaptive ``--cluster local`` (issue 24 item 3): the embedded LocalCluster made adaptive with
``--adapt-minimum 0 --adapt-maximum 2`` (dask's ``adapt``) has no worker while nothing is queued,
grows to the maximum while a job's tasks wait and returns to the minimum after it; and a worker
ended by ``--worker-lifetime`` mid-job (dask's ``--lifetime``, graceful: its tasks go back to the
scheduler; the local worker is restarted by its nanny) loses nothing: the job succeeds with the
numbers of the kernels called directly, chunks computed before and after the restart.

dask's own config sets how eagerly the cluster adapts (``distributed.adaptive.*``, given here
as ``DASK_*`` variables): a target duration of 1 s asks for both workers for this job's 65 tasks.
"""

from __future__ import annotations

import time

import httpx
import pytest

from conftest import submit, wait_job
from faults_cluster import F_STOP, INPUTS, N, assert_equals_direct, wait_for
from worker.store import JobStore

pytestmark = pytest.mark.timeout(400)

ADAPT_QUICKLY = {"DASK_DISTRIBUTED__ADAPTIVE__TARGET_DURATION": "1s", "DASK_DISTRIBUTED__ADAPTIVE__INTERVAL": "500ms",
                 "DASK_DISTRIBUTED__ADAPTIVE__WAIT_COUNT": "3"}


def workers(url: str) -> int:
    return httpx.get(f"{url}/health", timeout=30).json()["workers"]


#: 4 times the fault tests' points, in 64 chunks: about 6 s for one worker. The fault tests' own
#: 256 points (about 1.6 s) were done by the first worker ready before the second had loaded its
#: kernels, in one CI run of six, and the test failed its "both computed chunks".
GROW = {**INPUTS, "axes": {"F": {"start": 0.0, "stop": F_STOP, "num": 4 * N}}}


def test_adaptive_local_cluster_grows_to_the_maximum_with_a_job_and_back_to_the_minimum(server_factory, tmp_path):
    server = server_factory(tmp_path / "data", args=["--cluster", "local", "--adapt-minimum", "0", "--adapt-maximum", "2"],
                            env=ADAPT_QUICKLY)
    health = httpx.get(f"{server.url}/health").json()
    assert health["status"] == "ok" and health["workers"] == 0, health  # idle by design: not degraded
    job_id = submit(server.url, "lyapunov", GROW)
    seen = []
    while (info := httpx.get(f"{server.url}/jobs/{job_id}").json())["status"] not in ("successful", "failed"):
        seen.append(workers(server.url))
        time.sleep(0.2)
    assert info["status"] == "successful", info
    assert max(seen) == 2, seen
    assert wait_for(lambda: workers(server.url) == 0, 90, "back to the minimum", poll=0.5)
    records = JobStore(str((tmp_path / "data").resolve() / "jobs"), job_id).chunk_records()
    assert len({r[0]["worker"] for r in records.values()}) == 2  # both computed chunks


#: 24 times the fault tests' points, in 384 chunks: ~38 s for one worker here, three times its lifetime
#: (8 times took 8.8 s once a 16-point chunk's lane set stepped 16 lanes wide, not 64: issue 20).
N_LONG = 24 * N
LONG = {**INPUTS, "axes": {"F": {"start": 0.0, "stop": F_STOP, "num": N_LONG}}}


def test_a_worker_ended_by_its_lifetime_mid_job_loses_nothing(server_factory, tmp_path):
    data = tmp_path / "data"
    server = server_factory(data, workers=1, args=["--worker-lifetime", "12s", "--worker-lifetime-stagger", "0s"])
    job_id = submit(server.url, "lyapunov", LONG)
    info = wait_job(server.url, job_id, timeout=300)
    assert info["status"] == "successful", info
    records = JobStore(str(data.resolve() / "jobs"), job_id).chunk_records()
    assert len({r[0]["worker"] for r in records.values()}) >= 2, records  # one worker, restarted mid-job

    assert_equals_direct(server.url, job_id, N_LONG)
