"""Must show 2, class job-list: one test per requirement of OGC API - Processes 1.0's "Job list"
(core/requirements/job-list/*.adoc at the published 1.0.0, see tests/ogc_schemas.py), each named
after its ``/req/job-list/...`` identifier, against a live server of this module's own.

Besides three jobs computed there, the fixture writes jobs with chosen ``created``, ``started``
and ``finished`` times into that server's ledger (SQLite, shared with the running server), so
that every filter is checked against sets worked out from those times, not from the server's
answers. Those rows are never started by the server (it resumes jobs only at its start).

The published text labels the duration requirement (REQ_duration-response.adoc, anchor
``req_job-list_duration-response``) ``/req/job-list/status-response``, the status requirement's
label, a copy slip the later drafts fix; its test cites it as /req/job-list/duration-response.
Every requirement of the class applies here.
"""

from __future__ import annotations

import datetime as dt
import json
import sqlite3
from urllib.parse import parse_qsl, urlsplit

import httpx
import pytest

from conftest import ServerProcess, run_job, starts
from ogc_schemas import validate

pytestmark = pytest.mark.timeout(300)

TINY = {"axes": {"F": {"values": [0.5]}}, "options": {"transient_periods": 2, "periods": 4, "warmup_periods": 0}}
T0 = dt.datetime(2001, 2, 3, 4, 5, 6, 789000, tzinfo=dt.timezone.utc)  # the synthetic jobs' epoch


def stamp(seconds: float) -> str:
    """T0 + seconds as the ledger writes times."""
    return (T0 + dt.timedelta(seconds=seconds)).isoformat(timespec="milliseconds").replace("+00:00", "Z")


#: synthetic jobs: name -> (kind, status, created, started, finished) in seconds after T0 (None: not set);
#: "running since" is set relative to now at the fixture (its duration grows while the tests run)
SYNTHETIC = {
    "ok5": ("lyapunov", "successful", 0, 10, 15),          # ran 5 s
    "failed100": ("basin", "failed", 60, 70, 170),         # ran 100 s
    "dismissed20": ("lyapunov", "dismissed", 120, 130, 150),  # ran 20 s
    "dismissed_unstarted": ("basin", "dismissed", 180, None, 190),  # no start: no duration
    "accepted": ("lyapunov", "accepted", 240, None, None),
    "failed_unstarted": ("bifurcation", "failed", 300, None, 301),
}
RUNNING_FOR = 1000.0  # the synthetic running job started this long before the fixture (seconds)


@pytest.fixture(scope="module")
@starts("live")
def server(tmp_path_factory):
    srv = ServerProcess(tmp_path_factory.mktemp("ogc-jobs") / "data", workers=1)
    srv.start()
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def url(server) -> str:
    return server.url


@pytest.fixture(scope="module")
def jobs(server, url) -> dict[str, str]:
    """name -> job id: three computed jobs (two lyapunov, one basin) and the synthetic ones."""
    out = {
        "real_lyapunov_1": run_job(url, "lyapunov", {**TINY, "params": {"x0": 0.5}}),
        "real_basin": run_job(url, "basin", {"axes": {"x0": {"values": [0.5]}, "v0": {"values": [0.5]}},
                                             "options": TINY["options"]}),
        "real_lyapunov_2": run_job(url, "lyapunov", {**TINY, "params": {"x0": 0.25}}),
    }
    now = dt.datetime.now(dt.timezone.utc)
    running_since = (now - dt.timedelta(seconds=RUNNING_FOR)).isoformat(timespec="milliseconds").replace("+00:00", "Z")
    rows = dict(SYNTHETIC, running=("lyapunov", "running", None, "since", None))
    with sqlite3.connect(server.data_dir / "ledger.sqlite", timeout=30) as db:
        for i, (name, (kind, status, created, started, finished)) in enumerate(rows.items()):
            job_id = f"{0xabc000 + i:032x}"
            created_s = stamp(created) if created is not None else running_since
            started_s = running_since if started == "since" else (stamp(started) if started is not None else None)
            finished_s = stamp(finished) if finished is not None else None
            db.execute("INSERT INTO jobs (id, kind, status, spec, n_chunks, planned, created, started, finished, updated) "
                       "VALUES (?, ?, ?, ?, 1, 1, ?, ?, ?, ?)",
                       (job_id, kind, status, json.dumps({"kind": kind}), created_s, started_s, finished_s, created_s))
            out[name] = job_id
    return out


def listed(url: str, **params) -> list[str]:
    """Every job id the list names for these filters, across all its pages (next links)."""
    r = httpx.get(f"{url}/jobs", params={"limit": 1000, **params})
    assert r.status_code == 200, r.text
    ids, doc = [], r.json()
    while True:
        ids += [j["jobID"] for j in doc["jobs"]]
        nxt = [link for link in doc["links"] if link["rel"] == "next"]
        if not nxt:
            return ids
        doc = httpx.get(nxt[0]["href"]).json()


def names(jobs: dict[str, str], ids: list[str]) -> set[str]:
    by_id = {v: k for k, v in jobs.items()}
    return {by_id[i] for i in ids}


def param(url: str, name: str) -> dict:
    doc = httpx.get(f"{url}/openapi.json").json()
    (p,) = [p for p in doc["paths"]["/jobs"]["get"]["parameters"] if p["name"] == name]
    assert p["in"] == "query" and not p.get("required", False)
    return p


def array_of(p: dict, item_type: str) -> bool:
    schemas = p["schema"].get("anyOf", [p["schema"]])
    return any(s.get("type") == "array" and s["items"].get("type") == item_type for s in schemas)


def test_req_job_list_job_list_op(url):
    """/req/job-list/job-list-op: the server supports GET at the path ``/jobs``."""
    assert httpx.get(f"{url}/jobs").status_code == 200


def test_req_job_list_type_definition(url):
    """/req/job-list/type-definition: a query parameter ``type``, an array of strings."""
    assert array_of(param(url, "type"), "string")
    assert httpx.get(f"{url}/jobs", params=[("type", "process"), ("type", "other")]).status_code == 200


def test_req_job_list_type_response(url, jobs):
    """/req/job-list/type-response: ``type=process`` lists the jobs created by this OGC API -
    Processes (every job here); no ``type``, every job; any other type, none (no job here is of
    another type)."""
    everything = names(jobs, listed(url))
    assert everything == set(jobs)
    assert names(jobs, listed(url, type="process")) == everything
    assert names(jobs, listed(url, type=["process", "wps"])) == everything
    assert listed(url, type="wps") == []


def test_req_job_list_processID_mandatory(url, jobs):
    """/req/job-list/processID-mandatory: every statusInfo carries ``processID`` (and the API
    definition says so)."""
    for j in httpx.get(f"{url}/jobs", params={"limit": 1000}).json()["jobs"]:
        assert j["processID"] in ("lyapunov", "basin", "bifurcation"), j
    assert httpx.get(f"{url}/jobs/{jobs['real_basin']}").json()["processID"] == "basin"
    schema = httpx.get(f"{url}/openapi.json").json()["components"]["schemas"]["StatusInfo"]
    assert "processID" in schema["required"]


def test_req_job_list_processID_definition(url):
    """/req/job-list/processID-definition: a query parameter ``processID``, an array of strings."""
    assert array_of(param(url, "processID"), "string")


def test_req_job_list_processid_response(url, jobs):
    """/req/job-list/processid-response: only jobs whose processID is one of the values given."""
    kinds = {"real_lyapunov_1": "lyapunov", "real_lyapunov_2": "lyapunov", "real_basin": "basin", "running": "lyapunov",
             **{n: row[0] for n, row in SYNTHETIC.items()}}
    for wanted in (["basin"], ["lyapunov"], ["basin", "bifurcation"]):
        assert names(jobs, listed(url, processID=wanted)) == {n for n, k in kinds.items() if k in wanted}, wanted
    r = httpx.get(f"{url}/jobs", params={"processID": "nope"})
    assert r.status_code == 422 and r.json()["field"].startswith("processID")


def test_req_job_list_status_definition(url):
    """/req/job-list/status-definition: a query parameter ``status``, an array of strings (the
    status codes of statusCode.yaml)."""
    p = param(url, "status")
    schemas = p["schema"].get("anyOf", [p["schema"]])
    (arr,) = [s for s in schemas if s.get("type") == "array"]
    assert arr["items"]["type"] == "string"
    assert set(arr["items"]["enum"]) == {"accepted", "running", "successful", "failed", "dismissed"}


def test_req_job_list_status_response(url, jobs):
    """/req/job-list/status-response: only jobs whose status is one of the values given."""
    status = {"real_lyapunov_1": "successful", "real_lyapunov_2": "successful", "real_basin": "successful",
              "running": "running", **{n: row[1] for n, row in SYNTHETIC.items()}}
    for wanted in (["successful"], ["failed", "dismissed"], ["accepted", "running"]):
        assert names(jobs, listed(url, status=wanted)) == {n for n, s in status.items() if s in wanted}, wanted


def test_req_job_list_datetime_definition(url, jobs):
    """/req/job-list/datetime-definition: a query parameter ``datetime`` (a string): an RFC 3339
    date-time, or an interval with either end open as ``..`` or empty; anything else is refused
    naming the parameter."""
    assert param(url, "datetime")["schema"].get("anyOf", [{}])[0].get("type", "string") == "string"
    for value in (stamp(0), f"{stamp(0)}/{stamp(60)}", f"../{stamp(60)}", f"/{stamp(60)}", f"{stamp(0)}/..",
                  f"{stamp(0)}/", "2001-02-03T06:05:06.789+02:00", "2001-02-03t04:05:06z"):
        assert httpx.get(f"{url}/jobs", params={"datetime": value}).status_code == 200, value
    for value in ("yesterday", "2001-02-03", "2001-02-03T04:05:06", "../..", f"{stamp(60)}/{stamp(0)}",
                  f"{stamp(0)}/{stamp(1)}/{stamp(2)}", "2001-02-30T00:00:00Z"):
        r = httpx.get(f"{url}/jobs", params={"datetime": value})
        assert r.status_code == 422 and r.json()["field"] == "datetime", (value, r.text)


def test_req_job_list_datetime_response(url, jobs):
    """/req/job-list/datetime-response: only jobs whose ``created`` intersects the instant or
    interval (bounds included; time zones honoured)."""
    created = {n: row[2] for n, row in SYNTHETIC.items()}  # seconds after T0

    def within(lo, hi):
        return {n for n, c in created.items() if (lo is None or c >= lo) and (hi is None or c <= hi)}

    def synthetic(value):
        return names(jobs, listed(url, datetime=value)) - {"real_lyapunov_1", "real_lyapunov_2", "real_basin", "running"}

    assert synthetic(stamp(60)) == {"failed100"}                       # an instant: created exactly then
    assert synthetic(stamp(60.001)) == set()
    assert synthetic(f"{stamp(60)}/{stamp(180)}") == within(60, 180)  # both ends included
    assert synthetic(f"{stamp(60.001)}/{stamp(179.999)}") == within(61, 179)
    assert synthetic(f"../{stamp(120)}") == within(None, 120) == synthetic(f"/{stamp(120)}")
    assert synthetic(f"{stamp(240)}/..") == within(240, None) == synthetic(f"{stamp(240)}/")
    # the same instant written at +02:00
    local = (T0 + dt.timedelta(seconds=120)).astimezone(dt.timezone(dt.timedelta(hours=2)))
    assert synthetic(local.isoformat(timespec="milliseconds")) == {"dismissed20"}
    # the computed jobs were created today: an interval from an hour ago holds them and no synthetic job
    hour_ago = (dt.datetime.now(dt.timezone.utc) - dt.timedelta(hours=1)).isoformat()
    assert names(jobs, listed(url, datetime=f"{hour_ago}/..")) == {"real_lyapunov_1", "real_lyapunov_2", "real_basin",
                                                                   "running"}


def test_req_job_list_duration_definition(url):
    """/req/job-list/duration-definition: query parameters ``minDuration`` and ``maxDuration``,
    arrays of integers (one number of seconds each here; a negative or second value is refused
    naming the parameter)."""
    for name in ("minDuration", "maxDuration"):
        assert array_of(param(url, name), "integer"), name
        assert httpx.get(f"{url}/jobs", params={name: 10}).status_code == 200
        for bad in ("-1", "1.5", "soon"):
            r = httpx.get(f"{url}/jobs", params={name: bad})
            assert r.status_code == 422 and r.json()["field"].startswith(name), (name, bad, r.text)
        r = httpx.get(f"{url}/jobs", params=[(name, 1), (name, 2)])
        assert r.status_code == 422 and r.json()["field"] == name


def test_req_job_list_duration_response(url, jobs):
    """/req/job-list/duration-response (published with the label /req/job-list/status-response):
    a job's duration is finished - started once it ended, now - started while running; jobs not
    running nor ended (accepted) and jobs without a start are left out; minDuration and maxDuration
    bound it (seconds, both included); with ``status`` only those states are considered."""
    ran = {"ok5": 5, "failed100": 100, "dismissed20": 20, "running": RUNNING_FOR}  # at least, for running
    infos = {j["jobID"]: j for j in httpx.get(f"{url}/jobs", params={"limit": 1000}).json()["jobs"]}
    for name in ("real_lyapunov_1", "real_lyapunov_2", "real_basin"):
        info = infos[jobs[name]]
        ran[name] = (dt.datetime.fromisoformat(info["finished"].replace("Z", "+00:00"))
                     - dt.datetime.fromisoformat(info["started"].replace("Z", "+00:00"))).total_seconds()
    assert all(ran[n] < 5 for n in ("real_lyapunov_1", "real_lyapunov_2", "real_basin")), ran

    def expect(lo=None, hi=None, among=ran):
        return {n for n, d in among.items() if (lo is None or d >= lo) and (hi is None or d <= hi)}

    assert names(jobs, listed(url, minDuration=0)) == set(ran)  # the unstarted and the accepted left out
    assert names(jobs, listed(url, minDuration=10)) == expect(10) == {"failed100", "dismissed20", "running"}
    assert names(jobs, listed(url, maxDuration=10)) == expect(hi=10)
    assert names(jobs, listed(url, minDuration=5, maxDuration=5)) == {"ok5"}  # bounds included
    assert names(jobs, listed(url, minDuration=10, maxDuration=60)) == {"dismissed20"}
    assert names(jobs, listed(url, minDuration=40, maxDuration=3600)) == {"failed100", "running"}  # running: now - started
    assert names(jobs, listed(url, minDuration=int(RUNNING_FOR))) == {"running"}
    assert "running" not in names(jobs, listed(url, maxDuration=int(RUNNING_FOR) - 1))
    assert names(jobs, listed(url, minDuration=10, status="failed")) == {"failed100"}
    assert names(jobs, listed(url, maxDuration=1000, status=["accepted", "dismissed"])) == {"dismissed20"}


def test_req_job_list_limit_definition(url):
    """/req/job-list/limit-definition: a query parameter ``limit``, integer, minimum 1; maximum
    and default are the server's (/per/job-list/limit-default-minimum-maximum: 1000 and 100)."""
    p = param(url, "limit")
    assert p["schema"]["type"] == "integer" and p["schema"]["minimum"] == 1
    assert p["schema"]["maximum"] == 1000 and p["schema"]["default"] == 100
    for bad in (0, 1001):
        r = httpx.get(f"{url}/jobs", params={"limit": bad})
        assert r.status_code == 422 and r.json()["field"] == "limit"


def test_req_job_list_limit_response(url, jobs):
    """/req/job-list/limit-response: never more jobs than ``limit``, nor than its maximum."""
    total = len(jobs)
    for limit in (1, 2, 5, 1000):
        doc = httpx.get(f"{url}/jobs", params={"limit": limit}).json()
        assert len(doc["jobs"]) == min(limit, total) and doc["numberMatched"] == total
    assert len(httpx.get(f"{url}/jobs").json()["jobs"]) <= 100


def test_req_job_list_job_list_success(url, jobs):
    """/req/job-list/job-list-success: 200 and jobList.yaml."""
    r = httpx.get(f"{url}/jobs")
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    validate(r.json(), "jobList")


def test_req_job_list_links(url, jobs):
    """/req/job-list/links: a link to the response itself (rel self, keeping every filter); the job
    list is application/json only, so there is no alternate. /rec/job-list/next-1..3: next links
    walk the same selection without repeats or gaps (and prev goes back)."""
    filters = {"processID": "lyapunov", "minDuration": 0, "datetime": "2000-01-01T00:00:00Z/.."}
    first = httpx.get(f"{url}/jobs", params={**filters, "limit": 2}).json()
    (self_link,) = [link for link in first["links"] if link["rel"] == "self"]
    assert dict(parse_qsl(urlsplit(self_link["href"]).query)) == {k: str(v) for k, v in {**filters, "limit": 2,
                                                                                           "offset": 0}.items()}
    assert httpx.get(self_link["href"]).json() == first
    assert not [link for link in first["links"] if link["rel"] == "alternate"]
    expected = {"real_lyapunov_1", "real_lyapunov_2", "ok5", "dismissed20", "running"}
    ids, doc, pages = [], first, 0
    while True:
        pages += 1
        assert len(doc["jobs"]) <= 2
        ids += [j["jobID"] for j in doc["jobs"]]
        nxt = [link for link in doc["links"] if link["rel"] == "next"]
        if not nxt:
            break
        before, doc = doc, httpx.get(nxt[0]["href"]).json()
        (prev,) = [link for link in doc["links"] if link["rel"] == "prev"]
        assert httpx.get(prev["href"]).json()["jobs"] == before["jobs"]
    assert len(ids) == len(set(ids)) == first["numberMatched"] and names(jobs, ids) == expected and pages == 3
