"""``GET /jobs/{jobID}?wait=``: the server holds a status request until the job has ended (or
``wait`` seconds have passed), answers at once when it ends or is dismissed, refuses a bad
``wait``, and lets every held request go when it stops."""

from __future__ import annotations

import datetime as dt
import threading
import time

import httpx
import pytest

from conftest import submit, wait_job
from test_service_validation import problem

pytestmark = pytest.mark.timeout(300)

SHORT = {"axes": {"F": {"start": 0.0, "stop": 1.0, "num": 8}}, "options": {"transient_periods": 300, "periods": 300}}
# bounded orbits: ~10^7 point-periods, about 20 s of work on one core (a 6144-point map of 600
# periods takes ~8 s): long enough to wait on, never waited out (dismissed or stopped)
LONG = {"params": {"x0": 0.5, "v0": 0.0}, "axes": {"F": {"start": 0.0, "stop": 0.3, "num": 256}},
        "options": {"transient_periods": 20000, "periods": 20000, "duration": "fixed"}}


def _stamp(text: str) -> float:
    return dt.datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


def test_a_held_request_answers_when_the_job_ends(api, live_server):
    job = submit(live_server, "lyapunov", SHORT)
    r = api.get(f"/jobs/{job}", params={"wait": 50})
    answered = time.time()
    info = r.json()
    assert r.status_code == 200 and info["status"] == "successful", info
    # answered right after the ledger recorded the end (its own clock), not at the end of wait
    assert 0 <= answered - _stamp(info["finished"]) < 1.0, (answered, info["finished"])
    # an ended job: at once, with or without wait
    t0 = time.monotonic()
    assert api.get(f"/jobs/{job}", params={"wait": 50}).json()["status"] == "successful"
    assert time.monotonic() - t0 < 5


def test_wait_passes_then_a_dismissal_ends_a_held_request(api, live_server):
    job = submit(live_server, "lyapunov", LONG)
    t0 = time.monotonic()
    info = api.get(f"/jobs/{job}", params={"wait": 1.5}).json()
    held = time.monotonic() - t0
    assert info["status"] in ("accepted", "running") and 1.4 <= held < 10, (info, held)

    answer = {}

    def hold():
        t = time.monotonic()
        answer["info"] = httpx.get(f"{live_server}/jobs/{job}", params={"wait": 55}, timeout=90).json()
        answer["done"] = time.monotonic()

    th = threading.Thread(target=hold)
    th.start()
    time.sleep(1.0)
    assert th.is_alive()  # held
    dismissed = time.monotonic()
    assert api.delete(f"/jobs/{job}").status_code == 200
    th.join(30)
    assert answer["info"]["status"] == "dismissed", answer
    assert answer["done"] - dismissed < 2.0


@pytest.mark.parametrize("value", ["-1", "61", "nan", "inf", "soon"])
def test_a_bad_wait_is_422_naming_it(api, live_server, value):
    job = submit(live_server, "lyapunov", {"axes": {"F": {"values": [0.5]}}, "options": {"transient_periods": 1, "periods": 2}})
    problem(api.get(f"/jobs/{job}", params={"wait": value}), 422, "wait")


def test_stopping_the_server_answers_held_requests(server_factory):
    server = server_factory(workers=1)
    job = submit(server.url, "lyapunov", LONG)
    wait_job(server.url, job, until={"running"})
    answer = {}

    def hold():
        try:
            r = httpx.get(f"{server.url}/jobs/{job}", params={"wait": 55}, timeout=90)
            answer["status"] = r.status_code
            answer["info"] = r.json()
            answer["at"] = time.monotonic()
        except httpx.HTTPError as exc:  # noqa: BLE001
            answer["error"] = repr(exc)

    th = threading.Thread(target=hold)
    th.start()
    time.sleep(1.0)
    t0 = time.monotonic()
    server.stop()
    th.join(30)
    assert answer.get("status") == 200 and answer["info"]["status"] == "running", answer
    # answered as the stop began, not held to uvicorn's 10 s grace period (or the 55 s wait)
    assert answer["at"] - t0 < 3, answer["at"] - t0
