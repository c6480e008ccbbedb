"""The client and the command-line parsing helpers without a server (httpx.MockTransport).

The same calls against a live server are in tests/test_client_live.py.
"""

from __future__ import annotations

import json

import httpx
import pytest

from service import Client, JobFailed, ProblemError
from service.client import axis_spec, parse_assignments, parse_axis, parse_value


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
