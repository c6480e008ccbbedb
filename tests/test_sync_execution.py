"""Synchronous execution (issue 22): ``Prefer: wait=N`` answers a small job with its results.

* unit: the ``Prefer`` header's reading (RFC 7240), and the planner's estimate that decides
  "small" (a one-point 300-period trajectory is, a 64 x 64 map and a continuation are not);
* live (the session's server): the sync answer (200, results, ``Preference-Applied: wait=N``,
  ``Location``) whose strobe points equal ``rayduff_kernels.trajectory`` at the same inputs; the
  same request again, served from the stored result, says so (``via``); the async fallback for a
  job that is not small, for one that does not end in time, and for a ``wait`` that is not
  delta-seconds (ignored, RFC 7240 section 2); ``Client.run`` both ways; ``Job.explore``.
"""

from __future__ import annotations

import io
import time

import httpx
import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk
from ogc_schemas import validate
from rayduff.client import Client, Job
from service.config import Settings
from service.preferences import preferences, wait_seconds
from service.routes.sync_execution import is_small
from worker.planning import plan
from worker.spec import ScanSpec
from worker.work_estimate import point_periods

pytestmark = pytest.mark.timeout(300)

#: The paper's Fig. 7 parameters at a weak forcing: orbits from near the origin stay bounded (at
#: the default parameters they escape, and an escaped orbit's NaNs would compare equal to anything)
BOUNDED = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
           "F": 0.05}


# ---------------------------------------------------------------------- unit
def test_prefer_header_is_read_as_rfc_7240_says():
    assert preferences(["wait=10"]) == {"wait": "10"}
    # case-insensitive tokens, parameters dropped, several headers, the first instance wins
    assert preferences(["Respond-Async; foo=bar, WAIT=5", "wait=7, handling=lenient"]) == \
        {"respond-async": None, "wait": "5", "handling": "lenient"}
    assert preferences(['wait="12"']) == {"wait": "12"}  # a quoted-string value
    assert wait_seconds(preferences(["wait=10"])) == 10
    assert wait_seconds(preferences(["wait=0"])) == 0
    for bad in ("wait=abc", "wait=-1", "wait=1.5", "wait=", "wait", "wait=١٢"):  # the last: Arabic-Indic digits
        assert wait_seconds(preferences([bad])) is None, bad
    assert wait_seconds(preferences(["respond-async"])) is None


def spec_of(kind: str, inputs: dict) -> ScanSpec:
    return ScanSpec.parse(kind, inputs, max_points=10**6)


def test_small_is_the_planners_points_times_periods():
    limit = Settings().sync_max_point_periods
    click = spec_of("trajectory", {"params": {"x0": 0.5}, "options": {"periods": 300}})
    assert point_periods(click, plan(click)) == 1 * (300 + 300)  # the default transient, then 300 recorded
    assert is_small(click, limit)
    # a fixed-duration curve: points x (warmup + transient + periods)
    curve = spec_of("lyapunov", {"axes": {"F": {"values": [0.5, 1.0, 1.5]}},
                                 "options": {"duration": "fixed", "transient_periods": 20, "periods": 30,
                                             "warmup_periods": 5}})
    assert point_periods(curve, plan(curve)) == 3 * (5 + 20 + 30)
    # adaptive: the longest an orbit may run (max_transient_periods + periods, 5000 + 300 by default)
    grid = spec_of("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 64},
                                         "Omega": {"start": 0.5, "stop": 1.5, "num": 64}}})
    p = plan(grid)
    checked = 2 * sum(len(part) for part in p.checks)
    assert point_periods(grid, p) == (64 * 64 + checked) * (5000 + 300)
    assert not is_small(grid, limit)
    # no stated periods: no estimate, never small
    cont = spec_of("continuation", {"parameter": "F", "range": [0.0, 0.1],
                                    "seeds": [{"from": "state", "x": 0.0, "v": 0.0, "value": 0.0}]})
    assert point_periods(cont, plan(cont)) is None and not is_small(cont, 10**18)
    assert not is_small(click, 599) and is_small(click, 600)


# ---------------------------------------------------------------------- live
def execute(url: str, kind: str, inputs: dict, prefer: str | None, **body) -> httpx.Response:
    headers = {"Prefer": prefer} if prefer is not None else {}
    return httpx.post(f"{url}/processes/{kind}/execution", json={"inputs": inputs, **body}, headers=headers,
                      timeout=120)


def dataset_of(doc: dict) -> xr.Dataset:
    r = httpx.get(doc["netcdf"]["href"], timeout=120)
    assert r.status_code == 200, r.text
    return xr.open_dataset(io.BytesIO(r.content), engine="h5netcdf").load()


def test_a_small_job_is_answered_with_its_results(live_server):
    url = live_server
    params = {**BOUNDED, "x0": 0.3141, "v0": -0.2718}
    inputs = {"params": params, "options": {"periods": 300, "points_per_period": 16}}
    t0 = time.monotonic()
    r = execute(url, "trajectory", inputs, "wait=30")
    assert r.status_code == 200, r.text
    assert time.monotonic() - t0 < 30
    assert r.headers["preference-applied"] == "wait=30"
    assert r.headers["content-type"] == "application/json"
    job_id = r.headers["location"].rsplit("/", 1)[-1]
    assert r.headers["location"] == f"{url}/jobs/{job_id}"
    assert r.headers["content-location"] == f"{url}/jobs/{job_id}/results"
    doc = r.json()
    validate(doc, "results")
    assert {k: doc[k]["href"] for k in ("zarr", "netcdf", "plot")} == \
        {"zarr": f"{url}/jobs/{job_id}/zarr", "netcdf": f"{url}/jobs/{job_id}/result.nc",
         "plot": f"{url}/jobs/{job_id}/plot.png"}
    assert [link["href"] for link in doc["links"] if link["rel"] == "monitor"] == [f"{url}/jobs/{job_id}"]
    assert not [link for link in doc["links"] if link["rel"] == "via"]
    info = httpx.get(f"{url}/jobs/{job_id}").json()
    assert info["status"] == "successful" and info["chunksDone"] == info["chunks"] == 1, info

    # its data, one request away, is the kernels' at the same inputs
    ds = dataset_of(doc)
    want = rk.trajectory(params, {"samples": 1}, periods=300, points_per_period=16)
    for name in ("x_strobe", "v_strobe", "x", "v"):
        assert np.isfinite(want[name]).all(), name
        np.testing.assert_array_equal(ds[name].values[0], want[name], err_msg=name)
    assert ds["x_strobe"].shape == (1, 300) and np.isfinite(ds["x_strobe"].values).all()

    # the same request again: served from the stored result at once, and the answer says so
    again = execute(url, "trajectory", inputs, "wait=30")
    assert again.status_code == 200 and again.headers["preference-applied"] == "wait=30", again.text
    served = again.headers["location"].rsplit("/", 1)[-1]
    assert served != job_id
    assert [link["href"] for link in again.json()["links"] if link["rel"] == "via"] == [f"{url}/jobs/{job_id}"]

    # without the preference: as before, 201 and the statusInfo
    plain = execute(url, "trajectory", {**inputs, "options": {**inputs["options"], "fresh": True}}, None)
    assert plain.status_code == 201 and "preference-applied" not in plain.headers, plain.text
    validate(plain.json(), "statusInfo")


def test_the_wait_is_capped_by_the_setting(live_server):
    r = execute(live_server, "trajectory", {"params": {"x0": 0.2468}, "options": {"periods": 5}}, "wait=100000")
    assert r.status_code == 200 and r.headers["preference-applied"] == f"wait={Settings().sync_max_wait}", r.text


def test_a_job_not_small_is_answered_201_at_once(live_server):
    url = live_server
    inputs = {"axes": {"F": {"start": 0.1, "stop": 1.0, "num": 20}, "Omega": {"start": 0.8, "stop": 1.2, "num": 20}},
              "options": {"duration": "fixed", "transient_periods": 300, "periods": 300, "fresh": True}}
    assert not is_small(spec_of("lyapunov", inputs), Settings().sync_max_point_periods)  # 400 x 600 point-periods
    t0 = time.monotonic()
    r = execute(url, "lyapunov", inputs, "wait=30")
    elapsed = time.monotonic() - t0
    try:
        assert r.status_code == 201 and "preference-applied" not in r.headers, r.text
        assert elapsed < 10, elapsed
        validate(r.json(), "statusInfo")
        assert r.headers["location"] == f"{url}/jobs/{r.json()['jobID']}"
    finally:
        httpx.delete(f"{url}/jobs/{r.json()['jobID']}", timeout=60)


def test_a_small_job_not_ended_in_time_is_answered_201(live_server):
    url = live_server
    # small by its point-periods (2000), slow by its steps: 100000 per period, 2e8 in all (seconds)
    inputs = {"params": {"x0": 0.1357}, "options": {"transient_periods": 0, "periods": 2000, "points_per_period": 1,
                                                    "min_steps_per_period": 100000, "fresh": True}}
    assert is_small(spec_of("trajectory", inputs), Settings().sync_max_point_periods)
    t0 = time.monotonic()
    r = execute(url, "trajectory", inputs, "wait=1")
    elapsed = time.monotonic() - t0
    try:
        assert r.status_code == 201 and "preference-applied" not in r.headers, r.text
        assert 1.0 <= elapsed < 10, elapsed  # it waited the second it was allowed, then answered
        assert r.json()["status"] in ("accepted", "running"), r.json()
        validate(r.json(), "statusInfo")
    finally:
        httpx.delete(f"{url}/jobs/{r.json()['jobID']}", timeout=60)
    # wait=0: nothing is waited for
    r = execute(url, "trajectory", {"params": {"x0": 0.1358}, "options": {"periods": 5, "fresh": True}}, "wait=0")
    assert r.status_code == 201 and "preference-applied" not in r.headers, r.text


@pytest.mark.parametrize("prefer", ["wait=abc", "wait=-3", "wait=", "wait=2.5"])
def test_a_wait_that_is_not_delta_seconds_is_ignored(live_server, prefer):
    """RFC 7240 section 2: a preference the server cannot comply with is ignored, not an error:
    the usual 201, and no Preference-Applied."""
    r = execute(live_server, "trajectory", {"params": {"x0": 0.1111}, "options": {"periods": 5, "fresh": True}}, prefer)
    assert r.status_code == 201 and "preference-applied" not in r.headers, r.text
    validate(r.json(), "statusInfo")


def test_client_run_returns_the_finished_job(live_server):
    params = {**BOUNDED, "x0": -0.4242, "v0": 0.125}
    with Client(live_server) as client:
        t0 = time.monotonic()
        job = client.run("trajectory", params=params, periods=40, points_per_period=8)
        assert time.monotonic() - t0 < 30
        assert job.info["status"] == "successful" and job.info["jobID"] == job.id, job.info
        ds = job.dataset().load()
        want = rk.trajectory(params, {"samples": 1}, periods=40, points_per_period=8)
        assert np.isfinite(want["x_strobe"]).all()
        np.testing.assert_array_equal(ds["x_strobe"].values[0], want["x_strobe"])
        np.testing.assert_array_equal(ds["v_strobe"].values[0], want["v_strobe"])

        # a kind with no estimate (never small): answered 201, then waited for
        cont = client.run("continuation", inputs={"parameter": "F", "range": [0.0, 0.1],
                                                  "seeds": [{"from": "state", "x": 0.0, "v": 0.0, "value": 0.0}]},
                          max_points=4, check="none", fresh=True, wait=5, timeout=120)
        assert cont.info["status"] == "successful" and cont.info["processID"] == "continuation", cont.info
        with pytest.raises(ValueError, match="wait"):
            client.run("trajectory", params=params, wait=-1)


def test_job_explore_gives_the_job_page(live_server, monkeypatch):
    job = Job(Client("http://127.0.0.1:9/"), "0123456789abcdef0123456789abcdef")
    assert job.explore(open=False) == "http://127.0.0.1:9/?f=html#/jobs/0123456789abcdef0123456789abcdef"
    opened = []
    monkeypatch.setattr("webbrowser.open", lambda url, *a, **kw: opened.append(url) or True)
    assert job.explore() == job.page_url and opened == [job.page_url]
    # on a live server the URL (before its fragment, which only the page's script reads) is the web page
    with Client(live_server) as client:
        url = Job(client, job.id).explore(open=False)
        page = httpx.get(url.split("#", 1)[0], headers={"Accept": "application/json"})
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html"), page.text[:200]
        assert url.endswith("#/jobs/" + job.id)
