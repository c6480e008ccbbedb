"""Must show 2, class dismiss: one test per requirement of OGC API - Processes 1.0's "Dismiss"
(core/requirements/dismiss/*.adoc at the published 1.0.0, see tests/ogc_schemas.py), each named
after its ``/req/dismiss/...`` identifier, against the session's live server. Both requirements
apply here.
"""

from __future__ import annotations

import httpx
import pytest

from conftest import run_job, submit, wait_job
from ogc_schemas import EXC, validate

pytestmark = pytest.mark.timeout(240)

# seconds of work on the session's two workers (fixed windows: adaptive ones end settled orbits in
# tens of periods): still running when it is dismissed
LONGER = {"params": {"x0": 0.7}, "axes": {"F": {"start": 0.0, "stop": 2.0, "num": 64}},
          "options": {"transient_periods": 2000, "periods": 2000, "chunk_points": 8, "duration": "fixed"}}
TINY = {"params": {"x0": 0.7}, "axes": {"F": {"values": [0.5]}},
        "options": {"transient_periods": 2, "periods": 4, "warmup_periods": 0}}


def test_req_dismiss_job_dismiss_op(live_server):
    """/req/dismiss/job-dismiss-op: the server supports DELETE at ``/jobs/{jobID}`` (of a running
    job and of a successful one; an unknown id is 404 no-such-job)."""
    running = submit(live_server, "lyapunov", LONGER)
    wait_job(live_server, running, until=("running",), timeout=60)
    assert httpx.delete(f"{live_server}/jobs/{running}", timeout=60).status_code == 200
    done = run_job(live_server, "lyapunov", TINY)
    assert httpx.delete(f"{live_server}/jobs/{done}", timeout=60).status_code == 200
    r = httpx.delete(f"{live_server}/jobs/0123456789abcdef0123456789abcdef")
    assert r.status_code == 404 and r.json()["type"] == EXC + "no-such-job"


def test_req_dismiss_job_dismiss_success(live_server):
    """/req/dismiss/job-dismiss-success: 200, statusInfo.yaml, status ``dismissed``; the job says
    so from then on and its results are gone (404 no-such-job)."""
    for inputs in (LONGER, TINY):
        job_id = submit(live_server, "lyapunov", inputs)
        if inputs is TINY:
            assert wait_job(live_server, job_id)["status"] == "successful"
        r = httpx.delete(f"{live_server}/jobs/{job_id}", timeout=60)
        assert r.status_code == 200 and r.headers["content-type"] == "application/json"
        validate(r.json(), "statusInfo")
        assert r.json()["status"] == "dismissed" and r.json()["jobID"] == job_id
        assert httpx.get(f"{live_server}/jobs/{job_id}").json()["status"] == "dismissed"
        results = httpx.get(f"{live_server}/jobs/{job_id}/results")
        assert results.status_code == 404 and results.json()["type"] == EXC + "no-such-job"
