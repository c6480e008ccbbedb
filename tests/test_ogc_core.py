"""Must show 2, classes core and json: one test per requirement of OGC API - Processes - Part 1:
Core 1.0 (OGC 18-062r2), each named after its ``/req/...`` identifier, against a live server.

The requirement texts are the standard's (core/requirements/core/*.adoc and json/*.adoc of
opengeospatial/ogcapi-processes at bf31850, the published 1.0.0; see tests/ogc_schemas.py), and
the schemas the responses are validated against are its core/openapi/schemas. The server is this
module's own (1 worker; a fault hook holds one job running and fails another, see
the test-only worker preload tests/fault_inject.py; its store root can be made unwritable), so no other
test's jobs are touched.

Requirements whose conditions can never hold here, each with the reason (and a test that checks
the reason where it is a property of the server):

* ``/req/core/process-execute-sync-raw-value-one``, ``-sync-raw-value-multi``,
  ``-sync-raw-mixed-multi``: their condition is a synchronous execution of outputs by *value*;
  every output here is by reference only. A synchronous execution itself is negotiated by
  ``Prefer: wait=N`` for a small job (service/routes/sync_execution.py): ``-sync-document`` and
  ``-sync-raw-ref`` are tested; every process stays described ``async-execute`` only, so by
  /req/core/process-execute-default-execution-mode and -auto-execution-mode a request without
  ``Prefer``, or with ``respond-async``, is answered asynchronously. A job executed
  synchronously has its results at ``/jobs/{jobID}/results`` too (/req/core/job-results-success-sync).
* ``/req/core/job-results-async-raw-value-one``, ``-async-raw-value-multi``,
  ``-async-raw-mixed-multi``: their condition is an output transmitted by *value*; every output
  here is by reference only (``outputTransmission: [reference]``; a request for ``value`` is
  refused with a 422 naming the field), test_value_transmission_requirements_cannot_apply.
* ``/req/core/process-execute-input-array``: its condition is an input of maxOccurs > 1; every
  input here (params, axes, options, and a continuation's parameter, range, seeds, values) has
  maxOccurs 1 (a list of seeds is one value).
* ``/req/core/process-execute-input-mixed-type``: its condition is an input whose schema offers
  several media types (``oneOf`` of formats); every input here is one JSON value (an object, or
  a continuation's list, its parameter's name) of one media type.
* ``/req/core/process-execute-input-inline-binary``, ``/req/core/process-execute-input-inline-bbox``:
  no input here is binary or a bounding box (test_input_requirements_cannot_apply checks these three).

Deviation to know of: the 1.0 text gives ``raw`` as the default of the execute request's
``response``; this server presents a job that gave none as ``document`` (a JSON object of links,
200), as the standard's own abstract test /conf/core/job-results expects of GET
/jobs/{jobID}/results for a job created without it, and as every client of this service reads
it. ``response: raw`` is honoured when given (/req/core/job-results-async-raw-ref).
"""

from __future__ import annotations

import http.client
import re
import http.server
import json
import shutil
import time
import warnings
from urllib.parse import urlsplit

import httpx
import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk
import fault_inject
from conftest import ServerProcess, starts, wait_job
from loopback_http import LoopbackHTTP
from ogc_schemas import CONF, EXC, validate
from service.ledger import Job
from service.routes.results import failure_problem

pytestmark = pytest.mark.timeout(300)

KINDS = ("bifurcation", "lyapunov", "basin", "amplitude", "trajectory", "continuation", "bifurcation_curve",
         "attractors")
HELD_X0, FAILING_X0 = 0.0625, 0.03125  # the fault hook's markers (params.x0)
SIM = {"transient_periods": 20, "periods": 30}
F_VALUES = [0.25, 0.75]
TINY = {  # one small job of each kind (seconds at most on one worker)
    "bifurcation": {"axes": {"F": {"values": [0.5]}},
                    "options": {"transient_periods": 2, "periods": 4, "samples": 2, "warmup_periods": 0}},
    "lyapunov": {"axes": {"F": {"values": [0.5]}}, "options": {"transient_periods": 2, "periods": 4, "warmup_periods": 0}},
    "basin": {"axes": {"x0": {"values": [0.5]}, "v0": {"values": [0.5]}},
              "options": {"transient_periods": 2, "periods": 4, "warmup_periods": 0}},
    "amplitude": {"axes": {"Omega": {"values": [1.0]}}, "options": {"sweep_transient_periods": 2, "sweep_average_periods": 2}},
    "trajectory": {"options": {"transient_periods": 1, "periods": 2, "points_per_period": 4}},
    "continuation": {"parameter": "F", "range": [0.0, 0.1], "seeds": [{"from": "state", "x": 0.0, "v": 0.0, "value": 0.0}],
                     "options": {"max_points": 4, "check": "none"}},
    "bifurcation_curve": {"parameter": "F", "range": [0.0, 0.1], "bifurcation": "fold", "second_parameter": "Omega",
                          "second_range": [0.9, 1.1], "seeds": [{"from": "state", "x": 0.0, "v": 0.0, "value": 0.0}],
                          "options": {"max_points": 4, "check": "none"}},
    "attractors": {"axes": {"F": {"values": [0.5]}},
                   "options": {"ic_x0_num": 1, "ic_v0_num": 2, "max_transient_periods": 20, "periods": 4,
                               "warmup_periods": 0, "chaos_confirm_periods": 0}},
}
#: The inputs of each process beyond params, axes and options (a continuation's own).
OWN_INPUTS = {"continuation": {"parameter", "range", "seeds", "values"},
              "bifurcation_curve": {"parameter", "range", "seeds", "values", "bifurcation", "second_parameter",
                                    "second_range"}}


@pytest.fixture(scope="module")
@starts("live")
def server(tmp_path_factory):
    base = tmp_path_factory.mktemp("ogc-core")
    faults = [{"param": "x0", "value": HELD_X0, "chunk": 0, "pause_after_write": 6.0},
              {"param": "x0", "value": FAILING_X0, "chunk": 0}]
    # inputs by reference on, from this test's own loopback JSON server (listed explicitly: loopback is
    # refused unless listed, tests/test_input_references.py)
    srv = ServerProcess(base / "data", workers=1, args=["--chunk-retries", "0", "--store-root", str(base / "stores" / "jobs"),
                                                        "--input-references", "on", "--reference-hosts", "127.0.0.1",
                                                        "--reference-networks", "127.0.0.1"],
                        env=fault_inject.server_env(faults))
    srv.start()
    srv.stores = base / "stores"
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def url(server) -> str:
    return server.url


def post(url: str, kind: str, body: dict, **kw) -> httpx.Response:
    return httpx.post(f"{url}/processes/{kind}/execution", json=body, timeout=60, **kw)


def run(url: str, kind: str, body: dict) -> dict:
    r = post(url, kind, body)
    assert r.status_code == 201, r.text
    info = wait_job(url, r.json()["jobID"], timeout=120)
    assert info["status"] == "successful", (kind, info.get("message"), info)
    return info


@pytest.fixture(scope="module")
def done(url) -> str:
    """A successful lyapunov job (its results are read by several tests)."""
    return run(url, "lyapunov", {"inputs": {"params": {"x0": 0.5}, **TINY["lyapunov"]}})["jobID"]


def landing(url: str) -> dict:
    r = httpx.get(f"{url}/", headers={"Accept": "application/json"})
    assert r.status_code == 200
    return r.json()


def rel(links: list[dict], name: str) -> list[dict]:
    return [link for link in links if link.get("rel") == name]


def direct(F, **params) -> dict:
    """The kernels on the F axis (the lyapunov kind with SIM options computes exactly this)."""
    return rk.simulate({"F": np.asarray(F, float), **params}, rk.ScanOptions(**SIM, samples=1))


def open_http(url: str, job_id: str) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()


def assert_equals_kernels(ds: xr.Dataset, ref: dict) -> None:
    for name in ("lle", "lle2", "regime", "period", "escape_time", "resolved"):
        np.testing.assert_array_equal(ds[name].values, ref[name], err_msg=name)


# ---------------------------------------------------------------------- landing page
def test_req_core_landingpage_op(url):
    """/req/core/landingpage-op: the server supports GET at the path ``/``."""
    r = httpx.get(f"{url}/")
    assert r.status_code == 200


def test_req_core_landingpage_success(url):
    """/req/core/landingpage-success: 200, landingPage.yaml, links to the API definition
    (service-desc or service-doc), /conformance (rel .../conformance) and /processes (rel
    .../processes); /rec/job-list/job-list-landing-page: /jobs (rel .../job-list). A browser's
    Accept header gets the web page instead, which the JSON names as its alternate."""
    for headers in ({"Accept": "application/json"}, {}, {"Accept": "*/*"}):
        r = httpx.get(f"{url}/", headers=headers)
        assert r.status_code == 200 and r.headers["content-type"].startswith("application/json"), headers
        assert "accept" in r.headers["vary"].lower()
    doc = landing(url)
    validate(doc, "landingPage")
    links = doc["links"]
    assert rel(links, "service-desc") or rel(links, "service-doc")
    ogc = "http://www.opengis.net/def/rel/ogc/1.0/"
    for name, path in (("conformance", "/conformance"), ("processes", "/processes"), ("job-list", "/jobs")):
        (link,) = rel(links, ogc + name)
        assert link["href"] == url + path
    assert doc["title"] and doc["description"]
    # content negotiation: a browser gets the web page; ?f= chooses too
    browser = "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8"
    page = httpx.get(f"{url}/", headers={"Accept": browser})
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html") and "<html" in page.text.lower()
    (alternate,) = rel(links, "alternate")
    assert alternate["type"] == "text/html"
    assert httpx.get(alternate["href"]).headers["content-type"].startswith("text/html")
    (self_link,) = rel(links, "self")
    assert httpx.get(self_link["href"], headers={"Accept": browser}).json() == doc
    r = httpx.get(f"{url}/", headers={"Accept": "image/png"})
    assert r.status_code == 406 and r.headers["content-type"].startswith("application/problem+json")


# ---------------------------------------------------------------------- API definition
def test_req_core_api_definition_op(url):
    """/req/core/api-definition-op: every API definition the landing page links supports GET."""
    links = rel(landing(url)["links"], "service-desc") + rel(landing(url)["links"], "service-doc")
    assert links
    for link in links:
        assert httpx.get(link["href"]).status_code == 200, link


def test_req_core_api_definition_success(url):
    """/req/core/api-definition-success: 200 and an API definition document (OpenAPI 3, with
    every path of this API)."""
    (desc,) = rel(landing(url)["links"], "service-desc")
    r = httpx.get(desc["href"])
    assert r.status_code == 200
    doc = r.json()
    assert doc["openapi"].startswith("3.")
    for path in ("/", "/conformance", "/processes", "/processes/{kind}", "/processes/lyapunov/execution", "/jobs",
                 "/jobs/{jobID}", "/jobs/{jobID}/results"):
        assert path in doc["paths"], path
    (page,) = rel(landing(url)["links"], "service-doc")
    assert httpx.get(page["href"]).headers["content-type"].startswith("text/html")


# ---------------------------------------------------------------------- conformance
def test_req_core_conformance_op(url):
    """/req/core/conformance-op: the server supports GET at the path ``/conformance``."""
    assert httpx.get(f"{url}/conformance").status_code == 200


def test_req_core_conformance_success(url):
    """/req/core/conformance-success: 200, confClasses.yaml, listing the classes implemented
    (exactly core, json, job-list and dismiss: each tested by tests/test_ogc_*.py)."""
    r = httpx.get(f"{url}/conformance")
    assert r.status_code == 200
    validate(r.json(), "confClasses")
    assert sorted(r.json()["conformsTo"]) == sorted(CONF + c for c in ("core", "json", "job-list", "dismiss"))


def test_req_core_http(url):
    """/req/core/http: HTTP 1.1 (RFC 2616); the server speaks plain HTTP, so RFC 2818 (TLS) does
    not apply. A raw HTTP/1.1 request with two requests on one persistent connection."""
    parts = urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=30)
    for path in ("/conformance", "/processes"):
        conn.request("GET", path, headers={"Accept": "application/json"})
        r = conn.getresponse()
        body = r.read()
        assert r.version == 11 and r.status == 200 and json.loads(body), path
        assert r.getheader("content-length") == str(len(body))
    conn.close()
    assert httpx.head(f"{url}/jobs/0123456789abcdef0123456789abcdef/zarr").status_code == 404  # HEAD is understood


# ---------------------------------------------------------------------- process list
def _param(doc: dict, path: str, name: str) -> dict:
    (p,) = [p for p in doc["paths"][path]["get"]["parameters"] if p["name"] == name]
    return p


def test_req_core_process_list(url):
    """/req/core/process-list: the server supports GET at the path ``/processes``."""
    assert httpx.get(f"{url}/processes").status_code == 200


def test_req_core_pl_limit_definition(url):
    """/req/core/pl-limit-definition: a query parameter ``limit``, integer, minimum 1 (maximum and
    default are the server's, /per/core/pl-limit-default-minimum-maximum: 10000 and 10 here, as in
    the standard's fragment); a value out of range is refused naming it."""
    p = _param(httpx.get(f"{url}/openapi.json").json(), "/processes", "limit")
    assert p["in"] == "query" and not p.get("required", False)
    assert p["schema"]["type"] == "integer" and p["schema"]["minimum"] == 1
    assert p["schema"]["maximum"] == 10000 and p["schema"]["default"] == 10
    for value in (1, 10000):
        assert httpx.get(f"{url}/processes", params={"limit": value}).status_code == 200
    r = httpx.get(f"{url}/processes", params={"limit": 0})
    assert r.status_code == 422 and r.json()["field"] == "limit"


def test_req_core_pl_limit_response(url):
    """/req/core/pl-limit-response: no more process summaries than ``limit`` (nor than its maximum);
    the pages, followed by their next links, hold every process once."""
    for limit in (1, 2, 10000):
        assert len(httpx.get(f"{url}/processes", params={"limit": limit}).json()["processes"]) <= limit
    seen, href = [], f"{url}/processes?limit=2"
    while href:
        doc = httpx.get(href).json()
        assert len(doc["processes"]) <= 2
        seen += [p["id"] for p in doc["processes"]]
        nxt = rel(doc["links"], "next")
        href = nxt[0]["href"] if nxt else None
    assert seen == list(KINDS)


def test_req_core_process_list_success(url):
    """/req/core/process-list-success: 200 and processList.yaml."""
    r = httpx.get(f"{url}/processes")
    assert r.status_code == 200
    validate(r.json(), "processList")
    assert [p["id"] for p in r.json()["processes"]] == list(KINDS)


def test_req_core_pl_links(url):
    """/req/core/pl-links: a link to the response itself (rel self); the process list is
    application/json only, so there are no other media types to link (rel alternate)."""
    doc = httpx.get(f"{url}/processes", params={"limit": 3}).json()
    (self_link,) = rel(doc["links"], "self")
    assert httpx.get(self_link["href"]).json() == doc
    assert not rel(doc["links"], "alternate")


# ---------------------------------------------------------------------- process description
def test_req_core_process(url):
    """/req/core/process: the server supports GET at ``/processes/{processID}`` (every process)."""
    for kind in KINDS:
        assert httpx.get(f"{url}/processes/{kind}").status_code == 200, kind


def test_req_core_process_success(url):
    """/req/core/process-success: 200 and a process description (process.yaml: id, version,
    every input and output with its schema, job control options)."""
    for kind in KINDS:
        r = httpx.get(f"{url}/processes/{kind}")
        assert r.status_code == 200
        doc = r.json()
        validate(doc, "process")
        assert doc["id"] == kind and set(doc["inputs"]) == {"params", "axes", "options"} | OWN_INPUTS.get(kind, set())
        assert set(doc["outputs"]) == {"zarr", "netcdf", "plot"}
        assert doc["jobControlOptions"] == ["async-execute", "dismiss"] and doc["outputTransmission"] == ["reference"]


def test_req_core_process_exception_no_such_process(url):
    """/req/core/process-exception/no-such-process: an unknown process id is 404 with
    exception.yaml of type .../no-such-process (description and execution alike)."""
    for r in (httpx.get(f"{url}/processes/nope"), post(url, "nope", {"inputs": {}})):
        assert r.status_code == 404
        validate(r.json(), "exception")
        assert r.json()["type"] == EXC + "no-such-process"


# ---------------------------------------------------------------------- execution
def test_req_core_process_execute_op(url):
    """/req/core/process-execute-op: the server supports POST at ``/processes/{processID}/execution``
    (every process: one small job each, to successful)."""
    for kind in KINDS:
        run(url, kind, {"inputs": TINY[kind]})


def test_req_core_process_execute_request(url):
    """/req/core/process-execute-request: a body after execute.yaml, with its members inputs,
    outputs (output id -> format, transmissionMode) and response; ``subscriber`` belongs to the
    callback class, not offered: refused with a 422 naming it, and so are the output values
    this server does not offer (each naming its field)."""
    body = {"inputs": {"params": {"x0": 0.375}, **TINY["lyapunov"]},
            "outputs": {"zarr": {"format": {"mediaType": "application/vnd+zarr"}, "transmissionMode": "reference"},
                        "plot": {}},
            "response": "document"}
    info = run(url, "lyapunov", body)
    assert set(httpx.get(f"{url}/jobs/{info['jobID']}/results").json()) == {"zarr", "plot", "links"}
    refused = {
        "subscriber": {"subscriber": {"successUri": "http://127.0.0.1:1/done"}},
        "outputs.zarr.transmissionMode": {"outputs": {"zarr": {"transmissionMode": "value"}}},
        "outputs.zarr.format.mediaType": {"outputs": {"zarr": {"format": {"mediaType": "application/json"}}}},
        "outputs.netcdf.format.encoding": {"outputs": {"netcdf": {"format": {"encoding": "base64"}}}},
        "outputs.nope": {"outputs": {"nope": {}}},
        "outputs": {"outputs": {}},
        "response": {"response": "inline"},
    }
    for field, extra in refused.items():
        r = post(url, "lyapunov", {"inputs": TINY["lyapunov"], **extra})
        assert r.status_code == 422, (field, r.text)
        assert r.json()["field"] == field and r.headers["content-type"].startswith("application/problem+json")


class _JSONServer(LoopbackHTTP):
    """A loopback HTTP server answering GET /NAME with the JSON ``docs[NAME]``."""

    def __init__(self, docs: dict[str, object]):
        docs_ = {f"/{k}": json.dumps(v).encode() for k, v in docs.items()}

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802
                body = docs_.get(self.path)
                self.send_response(200 if body is not None else 404)
                self.send_header("Content-Type", "application/json")
                self.end_headers()
                self.wfile.write(body or b"{}")

            def log_message(self, *args):  # quiet
                pass

        super().__init__(Handler)


@pytest.fixture
def json_server():
    servers = []

    def start(docs):
        servers.append(_JSONServer(docs))
        return servers[-1]

    yield start
    for s in servers:
        s.close()


def test_req_core_process_execute_inputs(url, json_server):
    """/req/core/process-execute-inputs: input values in-line (by value) and by reference (a
    link to the JSON value): both compute what the kernels give on the same grid."""
    refs = json_server({"params": {"Omega": 1.1, "x0": 0.5}, "axes": {"F": {"values": F_VALUES}}})
    by_reference = run(url, "lyapunov", {"inputs": {"params": {"href": f"{refs.url}/params", "type": "application/json"},
                                                    "axes": {"href": f"{refs.url}/axes"}, "options": SIM}})
    inline = run(url, "lyapunov", {"inputs": {"params": {"Omega": 1.1, "x0": 0.5}, "axes": {"F": {"values": F_VALUES}},
                                              "options": {**SIM, "fresh": True}}})
    ref = direct(F_VALUES, Omega=1.1, x0=0.5)
    for info in (by_reference, inline):
        ds = open_http(url, info["jobID"])
        assert_equals_kernels(ds, ref)
        assert json.loads(ds.attrs["request"])["inputs"]["params"] == {"Omega": 1.1, "x0": 0.5}
    # a reference that cannot be had is a 422 naming it
    for href, field in ((f"{refs.url}/missing", "inputs.axes.href"), ("ftp://127.0.0.1/x", "inputs.axes.href")):
        r = post(url, "lyapunov", {"inputs": {"axes": {"href": href}}})
        assert r.status_code == 422 and r.json()["field"] == field, r.text


def test_req_core_process_execute_input_inline_object(url):
    """/req/core/process-execute-input-inline-object: an object input given as a qualified
    value (qualifiedInputValue.yaml: ``value`` the object, with its media type) is the same input
    as the object itself (the job's stored request is the in-line one; its values the kernels')."""
    qualified = {"params": {"value": {"Omega": 0.9, "x0": 0.5}, "mediaType": "application/json"},
                 "axes": {"value": {"F": {"values": F_VALUES}}},
                 "options": {"value": SIM, "mediaType": "application/json"}}
    info = run(url, "lyapunov", {"inputs": qualified})
    ds = open_http(url, info["jobID"])
    assert json.loads(ds.attrs["request"])["inputs"] == {"params": {"Omega": 0.9, "x0": 0.5},
                                                        "axes": {"F": {"values": F_VALUES}}, "options": SIM}
    assert_equals_kernels(ds, direct(F_VALUES, Omega=0.9, x0=0.5))
    r = post(url, "lyapunov", {"inputs": {"params": {"value": {"Omega": 1.0}, "mediaType": "text/plain"},
                                          "axes": {"F": {"values": [0.5]}}}})
    assert r.status_code == 422 and r.json()["field"] == "inputs.params.mediaType", r.text


def test_req_core_process_execute_input_validation(url, json_server):
    """/req/core/process-execute-input-validation: each input is validated against its
    description, in-line, qualified, or resolved from a reference as if given in-line: a bad
    value is refused with a 422 naming it, and nothing is created."""
    before = httpx.get(f"{url}/jobs").json()["numberMatched"]
    refs = json_server({"bad-params": {"Omega": -1.0}, "bad-axes": {"F": {"start": 0, "stop": 1}}})
    cases = [
        ({"params": {"Omega": -1.0}, "axes": {"F": {"values": [0.5]}}}, "inputs.params.Omega"),
        ({"params": {"value": {"Omega": "fast"}}, "axes": {"F": {"values": [0.5]}}}, "inputs.params.value.Omega"),
        # resolved from a reference: refused at the reference, without echoing what was fetched (issue 23)
        ({"params": {"href": f"{refs.url}/bad-params"}, "axes": {"F": {"values": [0.5]}}}, "inputs.params.href"),
        ({"axes": {"href": f"{refs.url}/bad-axes"}}, "inputs.axes.href"),
        ({"axes": {"F": {"values": [0.5]}}, "options": {"periods": 0}}, "inputs.options.periods"),
        ({"axes": {"Q": {"values": [0.5]}}}, "inputs.axes.Q"),
    ]
    for inputs, field in cases:
        r = post(url, "lyapunov", {"inputs": inputs})
        assert r.status_code == 422, (inputs, r.text)
        validate(r.json(), "exception")
        assert r.json()["field"] == field, (inputs, r.json())
    assert httpx.get(f"{url}/jobs").json()["numberMatched"] == before


def _async_created(r: httpx.Response, url: str) -> dict:
    assert r.status_code == 201, r.text
    validate(r.json(), "statusInfo")
    job_id = r.json()["jobID"]
    assert r.headers["location"] == f"{url}/jobs/{job_id}"
    return r.json()


def test_req_core_process_execute_default_execution_mode(url):
    """/req/core/process-execute-default-execution-mode: without Prefer, a process that can only
    be executed asynchronously (jobControlOptions: async-execute, dismiss) answers asynchronously."""
    assert "sync-execute" not in httpx.get(f"{url}/processes/lyapunov").json()["jobControlOptions"]
    r = post(url, "lyapunov", {"inputs": {"params": {"x0": 0.4375}, **TINY["lyapunov"]}})
    _async_created(r, url)
    assert "preference-applied" not in r.headers


def test_req_core_process_execute_auto_execution_mode(url):
    """/req/core/process-execute-auto-execution-mode: with ``Prefer: respond-async``, a process
    that can only be executed asynchronously answers asynchronously; /rec/core/process-execute-
    preference-applied: the answer says ``Preference-Applied: respond-async`` (a ``wait``
    preference beside it is not honoured, nor named)."""
    for prefer in ("respond-async", "wait=10, respond-async", "Respond-Async;foo=bar"):
        r = post(url, "lyapunov", {"inputs": {"params": {"x0": 0.4375}, **TINY["lyapunov"]}}, headers={"Prefer": prefer})
        _async_created(r, url)
        assert r.headers["preference-applied"] == "respond-async", prefer


def test_req_core_process_execute_default_outputs(url, done):
    """/req/core/process-execute-default-outputs: ``outputs`` omitted means every output of the
    process description: the results hold each of them."""
    described = set(httpx.get(f"{url}/processes/lyapunov").json()["outputs"])
    doc = httpx.get(f"{url}/jobs/{done}/results").json()
    assert described == {"zarr", "netcdf", "plot"} and set(doc) - {"links"} == described
    for oid in described:
        assert httpx.get(doc[oid]["href"], timeout=120).status_code in (200, 501), oid  # 501: plots not installed


def test_req_core_process_execute_success_async(url):
    """/req/core/process-execute-success-async: 201, a Location header linking the new job (an
    absolute URL), and statusInfo.yaml as the body."""
    r = post(url, "lyapunov", {"inputs": {"params": {"x0": 0.40625}, **TINY["lyapunov"]}})
    info = _async_created(r, url)
    status = httpx.get(r.headers["location"])
    assert status.status_code == 200 and status.json()["jobID"] == info["jobID"]


# ---------------------------------------------------------------------- job status
def test_req_core_job(url, done):
    """/req/core/job: the server supports GET at ``/jobs/{jobID}``."""
    assert httpx.get(f"{url}/jobs/{done}").status_code == 200


def test_req_core_job_success(url, done):
    """/req/core/job-success: 200 and statusInfo.yaml."""
    r = httpx.get(f"{url}/jobs/{done}")
    assert r.status_code == 200
    validate(r.json(), "statusInfo")
    assert r.json()["status"] == "successful" and r.json()["type"] == "process"


def test_req_core_job_exception_no_such_job(url):
    """/req/core/job-exception-no-such-job: an unknown job id is 404, exception.yaml, type .../no-such-job."""
    for job_id in ("0123456789abcdef0123456789abcdef", "nope"):
        r = httpx.get(f"{url}/jobs/{job_id}")
        assert r.status_code == 404
        validate(r.json(), "exception")
        assert r.json()["type"] == EXC + "no-such-job"


# ---------------------------------------------------------------------- job results
def test_req_core_job_results(url, done):
    """/req/core/job-results: the server supports GET at ``/jobs/{jobID}/results``."""
    assert httpx.get(f"{url}/jobs/{done}/results").status_code == 200


def test_req_core_job_results_async_raw_ref(url):
    """/req/core/job-results-async-raw-ref (as /req/core/process-execute-sync-raw-ref): for
    ``response: raw`` with outputs by reference, 204 with a ``Link`` header to each requested
    output, and nothing else; each link leads to its output."""
    body = {"inputs": {"params": {"x0": 0.46875}, **TINY["lyapunov"]}, "response": "raw",
            "outputs": {"zarr": {"transmissionMode": "reference"}, "netcdf": {}}}
    job_id = run(url, "lyapunov", body)["jobID"]
    r = httpx.get(f"{url}/jobs/{job_id}/results")
    assert r.status_code == 204 and r.content == b""
    hrefs = {}
    for target, params in re.findall(r"<([^>]*)>((?:\s*;\s*[^;,]+)*)", r.headers["link"]):  # RFC 8288 links
        attrs = dict(re.findall(r'(\w+)="([^"]*)"', params))
        media = httpx.get(f"{url}/processes/lyapunov").json()["outputs"][attrs["title"]]["schema"]["contentMediaType"]
        assert attrs["type"] == media and attrs["rel"], attrs
        hrefs[attrs["title"]] = target
    assert hrefs == {"zarr": f"{url}/jobs/{job_id}/zarr", "netcdf": f"{url}/jobs/{job_id}/result.nc"}, r.headers["link"]
    assert httpx.get(hrefs["zarr"]).json()["zarr_format"] == 3
    assert httpx.get(hrefs["netcdf"], timeout=120).headers["content-type"] == "application/x-netcdf"


def test_req_core_job_results_async_document(url):
    """/req/core/job-results-async-document (as /req/core/process-execute-sync-document): for
    ``response: document``, 200, application/json, results.yaml holding the requested outputs
    (here by reference: each a link)."""
    body = {"inputs": {"params": {"x0": 0.46875}, **TINY["lyapunov"]}, "response": "document",
            "outputs": {"zarr": {}}}
    job_id = run(url, "lyapunov", body)["jobID"]
    r = httpx.get(f"{url}/jobs/{job_id}/results")
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    doc = r.json()
    validate(doc, "results")
    assert set(doc) == {"zarr", "links"} and doc["zarr"]["href"] == f"{url}/jobs/{job_id}/zarr"
    assert httpx.get(doc["zarr"]["href"]).json()["zarr_format"] == 3


def test_req_core_job_results_exception_no_such_job(url):
    """/req/core/job-results-exception/no-such-job: 404, exception.yaml, type .../no-such-job."""
    r = httpx.get(f"{url}/jobs/0123456789abcdef0123456789abcdef/results")
    assert r.status_code == 404
    validate(r.json(), "exception")
    assert r.json()["type"] == EXC + "no-such-job"


def test_req_core_job_results_exception_results_not_ready(url):
    """/req/core/job-results-exception/results-not-ready: the results of a running job (held by
    the fault hook 6 s after its chunk) are 404, exception.yaml, type .../result-not-ready."""
    r = post(url, "lyapunov", {"inputs": {"params": {"x0": HELD_X0}, **TINY["lyapunov"]}})
    job_id = r.json()["jobID"]
    info = wait_job(url, job_id, until=("running", "successful", "failed"), timeout=60)
    assert info["status"] == "running", info
    r = httpx.get(f"{url}/jobs/{job_id}/results")
    assert r.status_code == 404, r.text
    validate(r.json(), "exception")
    assert r.json()["type"] == EXC + "result-not-ready"
    assert wait_job(url, job_id, timeout=60)["status"] == "successful"


def test_req_core_job_results_failed(url, server):
    """/req/core/job-results-failed: the results of a failed job are an error whose HTTP code and
    exception type correspond to the reason: a chunk whose computation raised is 500
    .../computation-failed; a store that cannot be written, 500 .../storage-failed; a request
    the server no longer accepts, 422 .../invalid-input; the detail is the job's message."""
    r = post(url, "lyapunov", {"inputs": {"params": {"x0": FAILING_X0}, **TINY["lyapunov"]}})
    info = wait_job(url, r.json()["jobID"], timeout=60)
    assert info["status"] == "failed" and "injected fault" in info["message"], info
    r = httpx.get(f"{url}/jobs/{info['jobID']}/results")
    assert r.status_code == 500, r.text
    validate(r.json(), "exception")
    assert r.json()["type"] == "urn:rayduff:problem:computation-failed" and "injected fault" in r.json()["detail"]

    # the store root made unwritable for one job (its parent a regular file), then put back
    stores, aside = server.stores, server.stores.parent / "stores-aside"
    shutil.move(str(stores), str(aside))
    stores.write_text("not a folder\n")
    try:
        r = post(url, "lyapunov", {"inputs": {"params": {"x0": 0.5625}, **TINY["lyapunov"]}})
        info = wait_job(url, r.json()["jobID"], timeout=60)
    finally:
        stores.unlink()
        shutil.move(str(aside), str(stores))
    assert info["status"] == "failed" and info["message"].startswith("could not write the result store"), info
    r = httpx.get(f"{url}/jobs/{info['jobID']}/results")
    assert r.status_code == 500 and r.json()["type"] == "urn:rayduff:problem:storage-failed", r.text

    # a job whose request this server no longer accepts (the executor's message for it)
    job = Job(id="f" * 32, kind="lyapunov", status="failed", spec={}, n_chunks=1, chunks_done=0, planned=True,
              message="the job's request is no longer valid: axes.F: unknown", created="", started=None,
              finished=None, updated="")
    problem = failure_problem(job)
    assert problem.status == 422 and problem.type == "urn:rayduff:problem:invalid-input"


# ---------------------------------------------------------------------- encodings: JSON
def test_req_json_definition(url, done):
    """/req/json/definition: 200-responses of /, /conformance, /processes, /processes/{processID},
    /jobs/{jobID} are application/json, and so is the execution's when asynchronous (always)."""
    for path in ("/", "/conformance", "/processes", "/processes/lyapunov", f"/jobs/{done}"):
        r = httpx.get(url + path, headers={"Accept": "application/json"})
        assert r.status_code == 200 and r.headers["content-type"] == "application/json", path
        r.json()
    r = post(url, "lyapunov", {"inputs": {"params": {"x0": 0.5}, **TINY["lyapunov"]}, "response": "document"},
             headers={"Accept": "application/json", "Prefer": "respond-async"})
    assert r.status_code == 201 and r.headers["content-type"] == "application/json"


# ---------------------------------------------------------------------- what cannot apply
def test_req_core_process_execute_sync_document(url):
    """/req/core/process-execute-sync-document: a synchronous answer (here negotiated by ``Prefer:
    wait=N`` for a small job, service/routes/sync_execution.py) with ``response: document`` is
    200, application/json, results.yaml; ``Preference-Applied`` names the wait applied. Every
    process stays described async-execute only, so a request without Prefer is still 201."""
    for kind in KINDS:
        assert "sync-execute" not in httpx.get(f"{url}/processes/{kind}").json()["jobControlOptions"]
    r = post(url, "lyapunov", {"inputs": {"params": {"x0": 0.59375}, **TINY["lyapunov"]}}, headers={"Prefer": "wait=30"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/json", r.text
    assert r.headers["preference-applied"] == "wait=30"
    validate(r.json(), "results")
    job_id = r.headers["location"].rsplit("/", 1)[-1]
    assert httpx.get(f"{url}/jobs/{job_id}").json()["status"] == "successful"


def test_req_core_process_execute_sync_raw_ref(url):
    """/req/core/process-execute-sync-raw-ref: synchronous, ``response: raw``, outputs by
    reference: 204, each output a ``Link`` header."""
    r = post(url, "lyapunov", {"inputs": {"params": {"x0": 0.609375}, **TINY["lyapunov"]}, "response": "raw"},
             headers={"Prefer": "wait=30"})
    assert r.status_code == 204 and not r.content and r.headers["preference-applied"] == "wait=30", r.text
    job_id = r.headers["location"].rsplit("/", 1)[-1]
    for path in ("zarr", "result.nc", "plot.png"):
        assert f"<{url}/jobs/{job_id}/{path}>" in r.headers["link"], r.headers["link"]


def test_sync_execution_of_a_failing_job_is_its_failure(url):
    """A small job that fails while the request waits: the problem its results are (500
    computation-failed, as /req/core/job-results-failed), with the same headers as a success."""
    r = post(url, "lyapunov", {"inputs": {"params": {"x0": FAILING_X0}, **TINY["lyapunov"],}}, headers={"Prefer": "wait=30"})
    assert r.status_code == 500 and r.headers["content-type"] == "application/problem+json", r.text
    validate(r.json(), "exception")
    assert r.json()["type"] == "urn:rayduff:problem:computation-failed" and "injected fault" in r.json()["detail"]
    assert r.headers["preference-applied"] == "wait=30" and r.headers["location"].startswith(f"{url}/jobs/")


def test_value_transmission_requirements_cannot_apply(url):
    """Why /req/core/job-results-async-raw-value-one, -raw-value-multi and -raw-mixed-multi cannot
    apply: every output is by reference only, and a request for one by value is refused."""
    for kind in KINDS:
        assert httpx.get(f"{url}/processes/{kind}").json()["outputTransmission"] == ["reference"]
    r = post(url, "lyapunov", {"inputs": TINY["lyapunov"], "response": "raw",
                               "outputs": {"zarr": {"transmissionMode": "value"}, "plot": {"transmissionMode": "reference"}}})
    assert r.status_code == 422 and r.json()["field"] == "outputs.zarr.transmissionMode"


def test_input_requirements_cannot_apply(url):
    """Why /req/core/process-execute-input-array, -input-mixed-type, -input-inline-binary and
    -input-inline-bbox cannot apply: every input of every process has maxOccurs 1 and is one JSON
    value (an object; a continuation's lists and parameter name), no choice of media types, no
    binary value, no bounding box."""
    for kind in KINDS:
        for name, desc in httpx.get(f"{url}/processes/{kind}").json()["inputs"].items():
            assert desc["maxOccurs"] == 1, (kind, name)
            want = "object" if name in ("params", "axes", "options") else desc["schema"]["type"]
            assert desc["schema"]["type"] == want in ("object", "array", "string"), (kind, name)
            assert "oneOf" not in desc["schema"], (kind, name)
            assert "contentMediaType" not in json.dumps(desc["schema"]) and "bbox" not in json.dumps(desc["schema"])
