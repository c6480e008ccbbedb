"""Fair shares and budgets (issue 23, must show 4, its test half; the measured half is
benchmarks/fair_share.py): the compute estimate, a job over its budget or its user's quota
refused before anything is planned, recorded or queued, the priority tiers, and the rate limit.
"""

from __future__ import annotations

import warnings

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

import service.routes.processes as processes
from service.app import create_app
from service.config import Settings
from service.executor import TIER_STEP, task_priority
from service.quotas import estimate_periods, tiers
from service.rate_limit import TokenBucket
from service.users import add_user
from worker.spec import ScanSpec

AXES = {"F": {"start": 0.1, "stop": 1.0, "num": 100}}


def spec(**options):
    return ScanSpec.parse("lyapunov", {"axes": AXES, "options": options}, max_points=10**6)


def test_the_estimate_counts_points_times_periods_and_the_check_twice():
    # 100 points x (transient + periods) for a fixed duration
    assert estimate_periods(spec(duration="fixed", transient_periods=10, periods=20, check="none")) == 100 * 30
    # every point checked at half the step: the planner counts it twice more
    assert estimate_periods(spec(duration="fixed", transient_periods=10, periods=20, check="all")) == 3 * 100 * 30
    assert estimate_periods(spec(duration="fixed", transient_periods=10, periods=20, check="sample",
                                 check_fraction=0.25)) == int(1.5 * 100 * 30)
    # adaptive: the most a trajectory may run
    assert estimate_periods(spec(duration="adaptive", max_transient_periods=1000, periods=50,
                                 chaos_confirm_periods=400, check="none")) == 100 * 1050
    assert estimate_periods(spec(duration="adaptive", max_transient_periods=100, periods=50,
                                 chaos_confirm_periods=4000, check="none")) == 100 * 4000


def test_tiers_put_the_least_loaded_first():
    assert tiers({"a": 10**9, "b": 100, None: 0}) == {None: 0, "b": 1, "a": 2}
    assert tiers({"a": 5, "b": 5}) == {"a": 0, "b": 0}
    # every task of tier 0 outranks every task of tier 1, whatever their ranks
    assert task_priority(10**6, 0) > task_priority(0, 1) and TIER_STEP > 10**6
    assert task_priority(3) == -3


def test_a_token_bucket_allows_a_burst_then_the_rate():
    now = [0.0]
    bucket = TokenBucket(rate_per_s=0.5, burst=2, clock=lambda: now[0])
    assert bucket.take("a") == 0 and bucket.take("a") == 0
    assert bucket.take("a") == pytest.approx(2.0)  # one token per 2 s
    assert bucket.take("b") == 0  # another client has its own
    now[0] += 2.0
    assert bucket.take("a") == 0 and bucket.take("a") == pytest.approx(2.0)


class NoCompute:
    ready = type("E", (), {"is_set": staticmethod(lambda: True)})()

    def __init__(self):
        self.enqueued = []

    def enqueue(self, job_id): self.enqueued.append(job_id)
    def cancel(self, job_id): pass
    def workers(self): return {}
    def scheduler_address(self): return None
    def store(self, job_id): raise AssertionError("no store is made for a refused job")


def _app(tmp_path, root_path="", **settings):
    """The app with one user, and a client of hers; ``root_path``: under a reverse proxy's prefix,
    its requests' paths carry it (as uvicorn's ``--root-path`` gives them: ``/rayduff/jobs``)."""
    users = tmp_path / "users.json"
    token = add_user(users, "alice")
    executor = NoCompute()
    app = create_app(Settings(data_dir=str(tmp_path / "data"), users_file=str(users), **settings), executor=executor)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        client = TestClient(app, headers={"Authorization": f"Bearer {token}"}, root_path=root_path)
    return app, client, executor


FIXED = {"duration": "fixed", "transient_periods": 10, "periods": 20, "check": "none"}


def test_a_job_over_its_budget_is_refused_before_anything_is_planned(tmp_path, monkeypatch):
    app, client, executor = _app(tmp_path, max_job_periods=2999)
    planned = []
    monkeypatch.setattr(processes, "plan", lambda *a, **k: planned.append(a) or pytest.fail("planned"))
    r = client.post("/processes/lyapunov/execution", json={"inputs": {"axes": AXES, "options": FIXED}})
    assert r.status_code == 413 and r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["type"] == "urn:rayduff:problem:over-budget" and body["field"] == "inputs"
    assert (body["limit"], body["estimate"], body["unit"]) == (2999, 3000, "trajectory-periods")
    assert "about 3,000 trajectory-periods" in body["detail"] and "budget of 2,999 per job" in body["detail"]
    ledger = app.state.rayduff.ledger
    assert planned == [] and executor.enqueued == [] and ledger.list(owner="alice")[1] == 0
    assert not (tmp_path / "data" / "jobs").exists()


def test_a_job_over_the_users_quota_is_429_with_retry_after(tmp_path):
    app, client, executor = _app(tmp_path, max_user_periods=5000)
    ok = client.post("/processes/lyapunov/execution", json={"inputs": {"axes": AXES, "options": FIXED}})
    assert ok.status_code == 201, ok.text  # 3000 in flight now
    r = client.post("/processes/lyapunov/execution", json={"inputs": {"axes": AXES, "options": {**FIXED, "periods": 21}}})
    assert r.status_code == 429 and r.headers["retry-after"] == "30"
    body = r.json()
    assert body["type"] == "urn:rayduff:problem:over-quota"
    assert (body["limit"], body["estimate"], body["inFlight"]) == (5000, 3100, 3000)
    assert len(executor.enqueued) == 1 and app.state.rayduff.ledger.list(owner="alice")[1] == 1


@pytest.mark.parametrize("root", ["", "/rayduff"])  # "/rayduff": behind a reverse proxy under that prefix
def test_submissions_past_the_rate_are_429_with_retry_after(tmp_path, root):
    app, client, executor = _app(tmp_path, root_path=root, submit_rate=1, submit_burst=2)
    codes = [client.post(f"{root}/processes/lyapunov/execution", json={"inputs": {"axes": AXES, "options": {**FIXED, "periods": p}}}
                         ).status_code for p in (20, 21, 22)]
    assert codes == [201, 201, 429]
    r = client.post(f"{root}/processes/lyapunov/execution", json={"inputs": {}})
    assert r.status_code == 429 and 50 <= int(r.headers["retry-after"]) <= 60
    assert r.json()["type"] == "urn:rayduff:problem:rate-limited"
    assert r.json()["instance"] == f"{root}/processes/lyapunov/execution"
    assert client.get(f"{root}/jobs").status_code == 200  # reading is not limited
