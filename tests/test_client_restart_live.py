"""Must show 8 (issue 23): ``job.wait()`` of the Python client keeps waiting through an API restart
(the server process stopped, then started again on the same port and data folder) and returns
the finished job; its result is the same as that of the same request computed without a restart.

The wait runs on a thread; the test stops the service while the job runs, keeps it down a few
seconds (the client's requests meanwhile are refused connections, retried with backoff by its
retry transport, rayduff/retrying.py), and starts it again; the restarted service resumes the job.
"""

from __future__ import annotations

import threading
import time
import warnings

import httpx
import pytest
import xarray as xr

import rayduff
from conftest import run_job

pytestmark = pytest.mark.timeout(600)

INPUTS = {"params": {"Omega": 1.0}, "axes": {"F": {"start": 0.0, "stop": 2.0, "num": 240}},
          "options": {"chunk_points": 4}}  # default integration: 60 chunks, tens of seconds on 2 workers
DOWN_S = 5.0


def _open(url: str, job_id: str) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()


def test_job_wait_rides_out_an_api_restart(server_factory, tmp_path):
    server = server_factory(tmp_path / "data")
    client = rayduff.Client(server.url, retry_wait=300)
    job = client.submit("lyapunov", params=INPUTS["params"], axes={"F": (0.0, 2.0, 240)}, **INPUTS["options"])
    outcome: dict = {}

    def wait() -> None:
        try:
            outcome["info"] = job.wait(timeout=500)
        except Exception as exc:  # noqa: BLE001 -- handed to the test's thread, which asserts on it
            outcome["error"] = exc

    waiter = threading.Thread(target=wait, daemon=True)
    waiter.start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # the job under way, far from done
        info = httpx.get(f"{server.url}/jobs/{job.id}").json()
        if info["chunksDone"] >= 2:
            break
        time.sleep(0.05)
    assert info["status"] == "running" and info["chunksDone"] < info["chunks"], info

    server.stop()
    stopped_at = time.monotonic()
    with pytest.raises(httpx.ConnectError):
        httpx.get(f"{server.url}/health")  # down: the port refuses
    time.sleep(DOWN_S)
    assert waiter.is_alive() and not outcome, outcome  # still waiting through the outage
    server.start()  # the same port and data folder
    assert time.monotonic() - stopped_at >= DOWN_S

    waiter.join(timeout=500)
    assert not waiter.is_alive()
    assert "error" not in outcome, outcome.get("error")
    assert outcome["info"]["status"] == "successful" and outcome["info"]["jobID"] == job.id
    assert "resuming job " + job.id in server.log_text()

    # the result equals that of the same request computed in one go on the restarted service
    clean = run_job(server.url, "lyapunov", {**INPUTS, "options": {**INPUTS["options"], "fresh": True}}, timeout=400)
    resumed, reference = _open(server.url, job.id), _open(server.url, clean)
    xr.testing.assert_identical(resumed.drop_attrs(deep=False), reference.drop_attrs(deep=False))
    client.close()
