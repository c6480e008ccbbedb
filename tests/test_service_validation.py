"""Must show 4: invalid inputs get a 4xx problem+json naming the field; none gets a 500.
Also 404s (unknown process, job, store key), 413 and 429 for limits, and result-not-ready.
Each error of a problem carries a code of the closed set (issue 21), and so do the errors the
service raises: a code or a problem type outside its set is refused."""

from __future__ import annotations

import http.client
import json
import pickle
import time
from typing import get_args

import httpx
import pytest

from conftest import submit, wait_job
from rayduff_kernels.validation import ERROR_CODES, InputError
from service.problems import TYPES, Problem, ProblemType, field_error, invalid_input
from worker.types import LimitExceeded

pytestmark = pytest.mark.timeout(300)

F_AXIS = {"F": {"start": 0, "stop": 1, "num": 3}}
OGC = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/"


def problem(r: httpx.Response, status: int, field: str | None = None) -> dict:
    assert r.status_code == status, (r.status_code, r.text)
    assert r.headers["content-type"].startswith("application/problem+json"), r.headers
    body = r.json()
    assert {"type", "title", "status", "detail"} <= set(body), body
    assert body["status"] == status
    if field is not None:
        assert body.get("field") == field, body
        assert field.split(".")[-1] in body["detail"] or field in body["detail"], body
    for error in body.get("errors") or []:
        assert error["code"] in ERROR_CODES, body
    return body


def post(api, kind: str, inputs=None, *, raw: str | bytes | None = None, body=None, headers=None):
    if raw is not None:
        return api.post(f"/processes/{kind}/execution", content=raw,
                        headers=headers or {"content-type": "application/json"})
    return api.post(f"/processes/{kind}/execution", json=body if body is not None else {"inputs": inputs})


@pytest.mark.parametrize(
    "kind, inputs, field",
    [
        ("lyapunov", {"params": {"G": 1.0}, "axes": F_AXIS}, "inputs.params.G"),
        ("lyapunov", {"params": {"lam": 1.0}, "axes": F_AXIS}, "inputs.params.lam"),
        ("lyapunov", {"axes": F_AXIS, "options": {"bogus": 1}}, "inputs.options.bogus"),
        ("lyapunov", {"axes": F_AXIS, "options": {"samples": 3}}, "inputs.options.samples"),  # not a lyapunov option
        ("bifurcation", {"axes": F_AXIS, "options": {"periods": 10, "samples": 20}}, "inputs.options.samples"),
        ("lyapunov", {"axes": F_AXIS, "options": {"periods": 0}}, "inputs.options.periods"),
        ("lyapunov", {"axes": F_AXIS, "options": {"periods": 2.5}}, "inputs.options.periods"),
        ("lyapunov", {"axes": F_AXIS, "options": {"check": "sometimes"}}, "inputs.options.check"),
        ("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 0}}}, "inputs.axes.F.num"),
        ("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": "5"}}}, "inputs.axes.F.num"),
        ("lyapunov", {"axes": {"F": {"start": 0, "stop": 1}}}, "inputs.axes.F"),
        ("lyapunov", {"axes": {"F": {"values": []}}}, "inputs.axes.F.values"),
        ("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 3, "step": 1}}}, "inputs.axes.F.step"),
        ("lyapunov", {"axes": {"G": {"values": [1.0]}}}, "inputs.axes.G"),
        ("lyapunov", {"params": {"F": 1.0}, "axes": F_AXIS}, "inputs.axes.F"),  # fixed and scanned
        ("lyapunov", {"params": {"Omega": 0.0}, "axes": F_AXIS}, "inputs.params.Omega"),
        ("lyapunov", {"params": {"Omega": -2.0}, "axes": F_AXIS}, "inputs.params.Omega"),
        ("lyapunov", {"axes": {"Omega": {"start": -1.0, "stop": 1.0, "num": 3}}}, "inputs.axes.Omega.start"),
        ("lyapunov", {"axes": {"Omega": {"values": [1.0, 0.0]}}}, "inputs.axes.Omega.values"),
        ("lyapunov", {}, "inputs.axes"),  # axes required
        ("lyapunov", {"axes": {}}, "inputs.axes"),
        ("lyapunov", {"axes": {"F": F_AXIS["F"], "alpha": {"values": [0.1]}, "beta": {"values": [0.1]}}}, "inputs.axes"),
        ("basin", {"axes": {"x0": {"values": [0.0, 1.0]}}}, "inputs.axes"),
        ("basin", {"axes": {"x0": {"values": [0.0]}, "F": {"values": [0.0]}}}, "inputs.axes.F"),
        ("amplitude", {"axes": {"x0": {"values": [0.0, 1.0]}}}, "inputs.axes.x0"),
        ("trajectory", {"axes": {"F": {"values": [1.0]}, "alpha": {"values": [1.0]}}}, "inputs.axes"),
        ("lyapunov", {"axes": F_AXIS, "extra": 1}, "inputs.extra"),
        ("lyapunov", {"params": {"F": True}, "axes": {"alpha": {"values": [0.1]}}}, "inputs.params.F"),
        ("lyapunov", {"params": {"F": "1"}, "axes": {"alpha": {"values": [0.1]}}}, "inputs.params.F"),
        ("lyapunov", {"params": {"F": None}, "axes": {"alpha": {"values": [0.1]}}}, "inputs.params.F"),
    ],
)
def test_invalid_inputs_name_the_field(api, kind, inputs, field):
    problem(post(api, kind, inputs), 422, field)


@pytest.mark.parametrize("kind, inputs, status, field, code", [
    ("lyapunov", {"axes": F_AXIS, "options": {"periods": 2.5}}, 422, "inputs.options.periods", "invalid_value"),
    ("lyapunov", {"axes": F_AXIS, "options": {"periods": 0}}, 422, "inputs.options.periods", "out_of_range"),
    ("bifurcation", {"axes": F_AXIS, "options": {"periods": 10, "samples": 20}}, 422, "inputs.options.samples",
     "out_of_range"),
    ("lyapunov", {"axes": F_AXIS, "options": {"bogus": 1}}, 422, "inputs.options.bogus", "unknown_name"),
    ("lyapunov", {"axes": F_AXIS, "extra": 1}, 422, "inputs.extra", "unknown_name"),
    ("basin", {"axes": {"x0": {"values": [0.0]}, "F": {"values": [0.0]}}}, 422, "inputs.axes.F", "not_allowed"),
    ("lyapunov", {"axes": {"F": {"start": 0, "stop": 1}}}, 422, "inputs.axes.F", "missing"),
    ("lyapunov", {"params": {"F": 1.0}, "axes": F_AXIS}, 422, "inputs.axes.F", "conflict"),
    ("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 10**7}}}, 413, "inputs.axes.F.num", "too_large"),
    ("continuation", {"parameter": "F", "range": [0.1, 0.5], "seeds": [{"from": "job", "job": "0" * 32, "point": 0}]},
     422, "inputs.seeds[0].job", "not_found"),
])
def test_the_problem_names_the_code(api, kind, inputs, status, field, code):
    body = problem(post(api, kind, inputs), status, field)
    assert [e["code"] for e in body["errors"]] == [code], body


def test_error_codes_are_a_closed_set():
    assert InputError(("a",), "bad").code == "invalid_value"  # the default, for most refusals
    assert InputError(("a", "b"), "required", missing=True).code == "missing"
    assert LimitExceeded(("a",), "over the limit").code == "too_large"
    error = InputError(("a",), "given twice", code="conflict")
    assert error.within("inputs").code == "conflict"
    assert pickle.loads(pickle.dumps(error)).code == "conflict"  # across dask's processes
    for refused in ("bogus", "Conflict", "", 3):
        with pytest.raises(TypeError, match="error code"):
            InputError(("a",), "bad", code=refused)
    with pytest.raises(TypeError, match="error code 'bogus'"):
        field_error("a", "bad", "bogus")
    with pytest.raises(TypeError, match="error code 'bogus'"):
        invalid_input([("a", "bad", "bogus")])
    assert invalid_input([("a", "bad")]).extra["errors"] == [{"field": "a", "message": "bad", "code": "invalid_value"}]


def test_problem_types_are_a_closed_set():
    assert set(TYPES) == set(get_args(ProblemType))
    assert Problem(404, "gone", type="no-such-job").type == TYPES["no-such-job"]
    assert Problem(400, "bad").type == "about:blank"
    # neither a name outside the table nor a URI of its own: a lookup that misses raises
    for refused in ("no-such-thing", "urn:rayduff:problem:unauthorized", "urn:rayduff:problem:invented"):
        with pytest.raises(TypeError, match="problem type"):
            Problem(400, "bad", type=refused)
    with pytest.raises(TypeError, match="problem type"):
        invalid_input([("a", "bad")], type="invalid_input")


@pytest.mark.parametrize(
    "raw, field",
    [
        ('{"inputs": {"params": {"F": NaN}, "axes": {"alpha": {"values": [0.1]}}}}', "inputs.params.F"),
        ('{"inputs": {"params": {"F": Infinity}, "axes": {"alpha": {"values": [0.1]}}}}', "inputs.params.F"),
        ('{"inputs": {"params": {"F": -1e999}, "axes": {"alpha": {"values": [0.1]}}}}', "inputs.params.F"),
        ('{"inputs": {"axes": {"F": {"values": [0.1, NaN]}}}}', "inputs.axes.F.values[1]"),
        ('{"inputs": {"axes": {"F": {"start": -Infinity, "stop": 1, "num": 3}}}}', "inputs.axes.F.start"),
        ('{"inputs": {"axes": {"F": {"start": 0, "stop": 1, "num": 3}}, "options": {"max_step": NaN}}}',
         "inputs.options.max_step"),
    ],
)
def test_non_finite_numbers(api, raw, field):
    problem(post(api, "lyapunov", raw=raw), 422, field)


@pytest.mark.parametrize("raw", ['{"inputs": {', "not json", "", '{"inputs": {"axes": }}', "\xff\xfe"])
def test_malformed_json(api, raw):
    body = problem(post(api, "lyapunov", raw=raw.encode("utf-8", "surrogateescape")), 400 if raw else 422)
    assert body.get("field") == "body"


@pytest.mark.parametrize("body", [[], [1, 2], "x", 3, None, {"inputs": []}, {"inputs": None}, {}])
def test_wrong_shapes(api, body):
    r = api.post("/processes/lyapunov/execution", content=json.dumps(body), headers={"content-type": "application/json"})
    problem(r, 422)


def test_wrong_content_type_is_4xx(api):
    r = api.post("/processes/lyapunov/execution", content=b"inputs=1", headers={"content-type": "text/plain"})
    assert 400 <= r.status_code < 500, r.text
    assert r.headers["content-type"].startswith("application/problem+json")


def test_points_limit_is_413(api):
    body = problem(post(api, "lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 10**7}}}), 413, "inputs.axes.F.num")
    assert "limit" in body["detail"]
    body = problem(post(api, "lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 2000},
                                                   "alpha": {"start": 0, "stop": 1, "num": 2000}}}), 413)
    assert body["field"].startswith("inputs.axes.")


def test_result_size_limit_is_413(api):
    # few points, but very long time series: over the default 4 GiB result limit
    inputs = {"axes": {"F": {"start": 0, "stop": 1, "num": 1000}},
              "options": {"periods": 100000, "points_per_period": 10000}}
    problem(post(api, "trajectory", inputs), 413, "inputs.axes")


def test_request_size_limit_is_413(api):
    raw = json.dumps({"inputs": {"axes": {"F": {"values": [0.5] * 400_000}}}})
    assert len(raw) > 1_000_000
    problem(post(api, "lyapunov", raw=raw), 413, "body")


def test_not_found_problems(api):
    body = problem(api.post("/processes/nope/execution", json={"inputs": {}}), 404)
    assert body["type"] == OGC + "no-such-process"
    body = problem(api.get("/processes/nope"), 404)
    assert body["type"] == OGC + "no-such-process"
    for path in ("/jobs/0123456789abcdef0123456789abcdef", "/jobs/../../etc/passwd", "/jobs/x",
                 "/jobs/0123456789abcdef0123456789abcdef/results"):
        r = api.get(path)
        assert r.status_code == 404, (path, r.text)
        assert r.headers["content-type"].startswith("application/problem+json")
    body = problem(api.delete("/jobs/0123456789abcdef0123456789abcdef"), 404)
    assert body["type"] == OGC + "no-such-job"
    problem(api.get("/no/such/route"), 404)
    problem(api.put("/jobs"), 405)


def test_job_list_filters_validated(api):
    assert problem(api.get("/jobs", params={"status": "sleeping"}), 422)["field"].startswith("status")
    problem(api.get("/jobs", params={"limit": 0}), 422, "limit")
    assert problem(api.get("/jobs", params={"kind": "nope"}), 422)["field"].startswith("kind")
    assert api.get("/jobs", params={"status": ["successful", "running"], "kind": "lyapunov", "limit": 5}).status_code == 200


def test_zarr_route_stays_inside_the_store(api, live_server, live_server_process):
    job_id = submit(live_server, "lyapunov", {"axes": {"F": {"values": [0.5]}},
                                              "options": {"transient_periods": 1, "periods": 2, "warmup_periods": 0}})
    assert wait_job(live_server, job_id)["status"] == "successful"
    assert api.get(f"/jobs/{job_id}/zarr/zarr.json").status_code == 200
    assert api.head(f"/jobs/{job_id}/zarr/zarr.json").status_code == 200
    # raw request targets (http.client does not normalise dot segments the way httpx does)
    host, port = live_server.rsplit("//", 1)[1].split(":")
    for key in ("../chunks/0", "..%2Fchunks", "%2e%2e/%2e%2e/ledger.sqlite", "lle/../../dismissed", "/etc/passwd",
                "lle", "lle/", "nothing.json", "..", "../..", "./zarr.json", "lle%5Czarr.json", "%00", "lle/c/../../.."):
        conn = http.client.HTTPConnection(host, int(port), timeout=30)
        conn.request("GET", f"/jobs/{job_id}/zarr/{key}")
        r = conn.getresponse()
        data = r.read()
        conn.close()
        assert r.status == 404, (key, r.status, data[:300])
        assert r.getheader("content-type").startswith("application/problem+json")
    # the chunk records beside the store exist but are not reachable
    assert (live_server_process.data_dir / "jobs" / job_id / "chunks" / "0").is_dir()


def test_running_job_results_not_ready_then_dismissed(api, live_server, live_server_process):
    # big enough to be running for a while: 4000 points of 600 periods (fixed windows)
    job_id = submit(live_server, "lyapunov", {"axes": {"F": {"start": 0, "stop": 2, "num": 400},
                                                       "alpha": {"start": 0, "stop": 1, "num": 10}},
                                              "options": {"chunk_points": 20, "duration": "fixed"}})
    wait_job(live_server, job_id, until=("running",))
    body = problem(api.get(f"/jobs/{job_id}/results"), 404)
    assert body["type"] == OGC + "result-not-ready"
    for path in ("result.nc", "plot.png"):
        assert problem(api.get(f"/jobs/{job_id}/{path}"), 404)["type"] == OGC + "result-not-ready"
    r = api.delete(f"/jobs/{job_id}")
    assert r.status_code == 200 and r.json()["status"] == "dismissed"
    assert api.get(f"/jobs/{job_id}").json()["status"] == "dismissed"
    store = live_server_process.data_dir / "jobs" / job_id
    assert not (store / "result.zarr").exists()
    time.sleep(2.0)  # tasks that were running stop at their next block and write nothing
    assert not (store / "result.zarr").exists() and not (store / "chunks").exists()
    problem(api.get(f"/jobs/{job_id}/zarr/zarr.json"), 404)
    problem(api.get(f"/jobs/{job_id}/results"), 404)
    # dismissing again is harmless
    assert api.delete(f"/jobs/{job_id}").json()["status"] == "dismissed"


def test_queued_jobs_limit_is_429(server_factory):
    server = server_factory(args=["--max-queued-jobs", "1"], workers=1)
    slow = {"axes": {"F": {"start": 0, "stop": 2, "num": 200}}, "options": {"chunk_points": 10}}
    first = submit(server.url, "lyapunov", slow)
    r = httpx.post(f"{server.url}/processes/lyapunov/execution", json={"inputs": slow})
    body = problem(r, 429)
    assert r.headers.get("retry-after")
    assert "retry" in body["detail"]
    assert httpx.delete(f"{server.url}/jobs/{first}").json()["status"] == "dismissed"
    second = submit(server.url, "lyapunov", {"axes": {"F": {"values": [0.5]}}, "options": {"periods": 5, "transient_periods": 1}})
    assert wait_job(server.url, second)["status"] == "successful"


def test_openapi_and_descriptions(api):
    doc = api.get("/openapi.json").json()
    for kind in ("bifurcation", "lyapunov", "basin", "amplitude", "trajectory"):
        assert f"/processes/{kind}/execution" in doc["paths"]
        desc = api.get(f"/processes/{kind}").json()
        assert desc["id"] == kind
        props = desc["inputs"]["params"]["schema"]["properties"]
        assert props["lambda"]["default"] == 1.0 and props["Omega"]["exclusiveMinimum"] == 0
        assert props["F"]["x-unit"] == "1" and props["F"]["description"]
        opts = desc["inputs"]["options"]["schema"]["properties"]
        # every option has a default; chunk_points' depends on the grid, so its description says how
        assert all(("default" in o or "Default: 1/8 of the grid's points" in o["description"]) and o.get("description")
                   for o in opts.values())
        assert "default" not in opts["chunk_points"] and opts["chunk_points"]["type"] == "integer"
    procs = api.get("/processes").json()["processes"]
    assert [p["id"] for p in procs] == ["bifurcation", "lyapunov", "basin", "amplitude", "trajectory", "continuation",
                                        "bifurcation_curve", "attractors"]
    for kind in ("continuation", "bifurcation_curve"):  # one branch per chunk (task) unless asked otherwise
        opts = api.get(f"/processes/{kind}").json()["inputs"]["options"]["schema"]["properties"]
        assert all("default" in o and o.get("description") for o in opts.values())
        assert opts["chunk_points"]["default"] == 1
    health = api.get("/health").json()
    assert health["status"] == "ok" and health["workers"] == 2 and health["ledger"] == "ok"
