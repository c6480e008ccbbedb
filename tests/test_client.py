"""The client and the command-line parsing helpers without a server (httpx.MockTransport).

The same calls against a live server are in tests/test_client_live.py.
"""

from __future__ import annotations

import json

import httpx
import pytest

from rayduff import Client, JobFailed, ProblemError
from rayduff.errors import RayduffError
from rayduff.parsing import axis_spec, parse_assignments, parse_axis, parse_value


def test_parse_axis_and_values():
    assert parse_axis("F=0:30:600") == ("F", {"start": 0, "stop": 30, "num": 600})
    assert parse_axis("Omega=0.1:3:5") == ("Omega", {"start": 0.1, "stop": 3, "num": 5})
    assert parse_axis("F=5,10,15") == ("F", {"values": [5, 10, 15]})
    assert axis_spec((0, 1, 3)) == {"start": 0, "stop": 1, "num": 3}
    assert axis_spec([1, 2]) == {"values": [1.0, 2.0]}
    assert parse_value("1/3") == pytest.approx(1 / 3)
    assert parse_value("true") is True and parse_value("none") == "none" and parse_value("7") == 7
    assert parse_assignments(["Omega=1/3", "F=2.5"]) == {"Omega": pytest.approx(1 / 3), "F": 2.5}
    for bad in ("F", "F=0:30", "F=0:30:1.5", "=3", "F=a:b:3"):
        with pytest.raises(ValueError):
            parse_axis(bad)


def _server(handler):
    return Client("http://rayduff.test", transport=httpx.MockTransport(handler))


def test_problem_detail_is_raised():
    problem = {"type": "https://rayduff/errors/invalid-input", "title": "Invalid input", "status": 422,
               "detail": "params.Omega: must be > 0", "field": "params.Omega"}

    def handler(request):
        assert request.url.path == "/processes/lyapunov/execution"
        body = json.loads(request.content)
        assert body == {"inputs": {"params": {"Omega": -1}, "axes": {"F": {"start": 0, "stop": 1, "num": 2}},
                                   "options": {"periods": 10}}}
        return httpx.Response(422, json=problem, headers={"content-type": "application/problem+json"})

    with _server(handler) as c, pytest.raises(ProblemError) as info:
        c.submit("lyapunov", params={"Omega": -1}, axes={"F": (0, 1, 2)}, periods=10)
    exc = info.value
    assert exc.status == 422 and exc.detail == "params.Omega: must be > 0"
    assert exc.problem["field"] == "params.Omega"
    assert "params.Omega: must be > 0" in str(exc) and "422" in str(exc)


def test_submit_wait_and_failure():
    states = iter(["accepted", "running", "running", "successful"])

    def handler(request):
        if request.method == "POST":
            return httpx.Response(201, json={"jobID": "j1", "status": "accepted", "processID": "basin"},
                                  headers={"Location": "/jobs/j1"})
        if request.url.path == "/jobs/j1":
            s = next(states)
            return httpx.Response(200, json={"jobID": "j1", "status": s, "progress": 50, "processID": "basin"})
        if request.url.path == "/jobs/j2":
            return httpx.Response(200, json={"jobID": "j2", "status": "failed", "message": "boom"})
        return httpx.Response(404, json={"title": "Not Found", "status": 404, "detail": "no such job"})

    with _server(handler) as c:
        job = c.submit("basin")
        assert job.id == "j1"
        assert job.wait(poll=0.01)["status"] == "successful"
        with pytest.raises(JobFailed, match="boom"):
            c.job("j2").wait(poll=0.01)
        with pytest.raises(ProblemError, match="no such job") as info:
            c.job("nope").status()
        assert info.value.status == 404


def test_non_json_error_body():
    with _server(lambda r: httpx.Response(500, text="Internal Server Error")) as c, pytest.raises(ProblemError) as info:
        c.health()
    assert info.value.status == 500 and "Internal Server Error" in str(info.value)


# ----------------------------------------------------------------------------- retries (429, 503)
def _recording_sleep(monkeypatch):
    import rayduff.client as client_module

    slept: list[float] = []
    monkeypatch.setattr(client_module.time, "sleep", lambda s: slept.append(s))
    return slept


def test_429_is_retried_after_its_retry_after(monkeypatch):
    slept = _recording_sleep(monkeypatch)
    answers = iter([(429, "3"), (429, "1"), (201, None)])
    seen = []

    def handler(request):
        status, after = next(answers)
        seen.append(request.method)
        if status == 201:
            return httpx.Response(201, json={"jobID": "j9", "status": "accepted"}, headers={"Location": "/jobs/j9"})
        return httpx.Response(status, json={"title": "Too many jobs", "status": status, "detail": "queue full"},
                              headers={"Retry-After": after})

    with _server(handler) as c:
        job = c.submit("lyapunov", axes={"F": (0, 1, 2)})
    assert job.id == "j9" and seen == ["POST"] * 3
    assert slept == [3.0, 1.0]  # what each answer asked, not a guess


def test_503_gives_up_after_its_retries_with_a_clear_error(monkeypatch):
    from rayduff import ServerBusy

    slept = _recording_sleep(monkeypatch)
    calls = []

    def handler(request):
        calls.append(1)
        return httpx.Response(503, json={"title": "Service unavailable", "status": 503, "detail": "no workers"},
                              headers={"Retry-After": "2"})

    with Client("http://rayduff.test", transport=httpx.MockTransport(handler), retries=2) as c, \
            pytest.raises(ServerBusy) as info:
        c.health()
    exc = info.value
    assert len(calls) == 3 and slept == [2.0, 2.0] and exc.tries == 3 and exc.waited == 4.0
    assert isinstance(exc, ProblemError) and exc.status == 503
    text = str(exc)
    assert "503" in text and "3 tries" in text and "What to do" in text and "retry_wait" in text


def test_a_retry_after_past_the_budget_is_cut_to_it(monkeypatch):
    """The waits of one request add up to retry_wait at most (httpx-retries' total_timeout): a
    Retry-After past it is cut to what is left, and one last try is made then."""
    from rayduff import ServerBusy

    slept = _recording_sleep(monkeypatch)
    calls = []

    def handler(request):
        calls.append(1)
        return httpx.Response(429, json={"title": "Too many jobs", "status": 429}, headers={"Retry-After": "600"})

    with Client("http://rayduff.test", transport=httpx.MockTransport(handler), retry_wait=60) as c, \
            pytest.raises(ServerBusy) as info:
        c.submit("basin")
    assert slept == [60.0] and len(calls) == 2 and info.value.tries == 2 and info.value.waited == 60.0
    assert "429" in str(info.value) and "--max-queued-jobs" in str(info.value) and "600 s" in str(info.value)


def test_no_retries_when_asked_and_other_errors_are_not_retried(monkeypatch):
    slept = _recording_sleep(monkeypatch)
    calls = []

    def handler(request):
        calls.append(request.url.path)
        if request.url.path == "/health":
            return httpx.Response(429, headers={"Retry-After": "1"})
        return httpx.Response(500, text="boom")

    with Client("http://rayduff.test", transport=httpx.MockTransport(handler), retries=0) as c:
        with pytest.raises(ProblemError) as info:
            c.health()
        assert info.value.status == 429
        with pytest.raises(ProblemError) as info:
            c.processes()
        assert info.value.status == 500
    assert calls == ["/health", "/processes"] and slept == []
    with pytest.raises(ValueError, match="retries"):
        Client("http://rayduff.test", retries=-1)


@pytest.mark.parametrize("method", ["GET", "POST"])
def test_a_connection_refused_is_retried_with_backoff_for_every_method(monkeypatch, method):
    """The API restarting: nothing reached it, so any request is tried again, after 1, 2, 4 ... s
    (each less up to half: jitter) where no Retry-After is given."""
    slept = _recording_sleep(monkeypatch)
    calls = []

    def handler(request):
        calls.append(request.method)
        if len(calls) <= 3:
            raise httpx.ConnectError("connection refused", request=request)
        return httpx.Response(200, json={"ok": True})

    with _server(handler) as c:
        assert c.request(method, "health").json() == {"ok": True}
    assert calls == [method] * 4
    assert len(slept) == 3 and all(base / 2 <= s <= base for s, base in zip(slept, (1, 2, 4))), slept


def test_gateway_answers_and_broken_reads_are_retried_only_where_a_request_may_be_repeated(monkeypatch):
    """502/504 (a proxy whose upstream is away) and a read that broke: a GET again; a POST not
    (it may have reached the service: repeated, it would make a second job)."""
    slept = _recording_sleep(monkeypatch)
    calls = []

    def handler(request):
        calls.append((request.method, request.url.path))
        if request.url.path == "/broken":
            raise httpx.ReadError("connection reset", request=request)
        if sum(1 for c in calls if c == (request.method, request.url.path)) <= 2:
            return httpx.Response(502 if request.method == "GET" else 504, text="bad gateway")
        return httpx.Response(200, json={"ok": True})

    with Client("http://rayduff.test", transport=httpx.MockTransport(handler), retries=3) as c:
        assert c.request("GET", "jobs").json() == {"ok": True}
        with pytest.raises(ProblemError) as info:
            c.request("POST", "processes/basin/execution", json={})
        assert info.value.status == 504
        with pytest.raises(RayduffError):
            c.request("POST", "broken", json={})
        with pytest.raises(RayduffError):
            c.request("GET", "broken")
    assert calls[:3] == [("GET", "/jobs")] * 3 and calls[3] == ("POST", "/processes/basin/execution")
    assert calls.count(("POST", "/broken")) == 1 and calls.count(("GET", "/broken")) == 4  # 3 retries
    assert len(slept) == 2 + 3


def test_retry_after_forms():
    import email.utils

    from rayduff.client import retry_after

    assert retry_after("7", 0) == 7.0
    now = 1_700_000_000.0
    date = email.utils.formatdate(now + 30, usegmt=True)
    assert retry_after(date, 0, now=now) == pytest.approx(30.0)
    assert retry_after(email.utils.formatdate(now - 30, usegmt=True), 0, now=now) == 0.0  # already past
    assert [retry_after(None, k) for k in range(7)] == [1, 2, 4, 8, 16, 30, 30]  # no header: backing off
    assert retry_after("soon", 1) == 2.0


# ----------------------------------------------------------------------------- jobs(): every page
def _paged(all_ids, per_page, base="http://rayduff.test"):
    """A server listing ``all_ids`` ``per_page`` at a time, with OGC next links; returns (handler, pages)."""
    pages = []

    def handler(request):
        assert request.url.path == "/jobs"
        offset = int(request.url.params.get("offset", 0))
        limit = int(request.url.params.get("limit", per_page))
        pages.append((offset, limit))
        chunk = all_ids[offset:offset + limit]
        links = [{"rel": "self", "href": f"/jobs?limit={limit}&offset={offset}"}]
        if offset + limit < len(all_ids):
            links.append({"rel": "next", "href": f"{base}/jobs?limit={limit}&offset={offset + limit}"})
        return httpx.Response(200, json={"jobs": [{"jobID": j, "status": "successful", "processID": "basin"}
                                                  for j in chunk], "links": links})

    return handler, pages


def test_jobs_follows_every_next_link():
    ids = [f"j{i}" for i in range(7)]
    handler, pages = _paged(ids, 3)
    with _server(handler) as c:
        assert [j["jobID"] for j in c.jobs()] == ids
        assert pages == [(0, 3), (3, 3), (6, 3)]
        pages.clear()
        assert [j["jobID"] for j in c.jobs(limit=4, page_size=2)] == ids[:4]  # stops once it has enough
        assert pages == [(0, 2), (2, 2)]


def test_jobs_stops_on_a_self_link_and_refuses_another_host():
    def looping(request):
        return httpx.Response(200, json={"jobs": [{"jobID": "a"}], "links": [{"rel": "next", "href": "/jobs?page=2"}]})

    with _server(looping) as c:
        assert [j["jobID"] for j in c.jobs()] == ["a"]  # page 2 repeats page 2's link: visited once, kept once
    handler, _ = _paged(["a", "b", "c"], 2, base="http://elsewhere.test")
    with _server(handler) as c, pytest.raises(Exception, match="another server"):
        c.jobs()
