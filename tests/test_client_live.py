"""The Python client against a live server (the ``live_server`` fixture of tests/conftest.py)."""

from __future__ import annotations

import time

import httpx
import numpy as np
import pytest

from rayduff import Client, JobFailed, ProblemError

QUICK = {"transient_periods": 10, "periods": 10, "check": "none"}


@pytest.fixture
def client(live_server):
    with Client(live_server) as c:
        yield c


def test_processes(client):
    kinds = {p.get("id") or p.get("processID") for p in client.processes()}
    assert {"bifurcation", "lyapunov", "basin", "amplitude", "trajectory"} <= kinds
    assert client.process("lyapunov")


def test_submit_wait_dataset_plot(client, tmp_path):
    job = client.submit("lyapunov", params={"Omega": 1.0}, axes={"F": (0, 10, 5)}, **QUICK)
    assert job.info.get("status") in ("accepted", "running", "successful")
    info = job.wait(progress=True, timeout=120)
    assert info["status"] == "successful" and info["jobID"] == job.id
    ds = job.dataset()
    assert ds.attrs["kind"] == "lyapunov" and ds.attrs["job_id"] == job.id
    np.testing.assert_allclose(ds["F"].values, np.linspace(0, 10, 5))
    assert ds["F"].attrs["long_name"] and ds["F"].attrs["units"] == "1"
    assert ds["lle"].shape == (5,)
    png = job.plot(tmp_path / "p.png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and (tmp_path / "p.png").read_bytes() == png
    out = job.download(tmp_path / "r.nc")
    import xarray as xr

    with xr.open_dataset(out, engine="h5netcdf") as nc:
        np.testing.assert_allclose(nc["lle"].values, ds["lle"].values)
    assert any(job.id in (j.get("jobID") or "") for j in client.jobs())
    assert all(j["status"] == "successful" for j in client.jobs(status="successful"))
    assert job.links()


def test_cancel(client):
    job = client.submit("basin", axes={"x0": (-2, 2, 40), "v0": (-2, 2, 40)},
                        transient_periods=2000, periods=2000, check="none")
    info = job.cancel()
    assert info.get("status") == "dismissed" or job.status()["status"] == "dismissed"
    with pytest.raises(JobFailed) as exc:
        job.wait(timeout=30)
    assert exc.value.status == "dismissed"


def test_bad_request_carries_the_problem_detail(client):
    with pytest.raises(ProblemError) as info:
        client.submit("lyapunov", params={"Omega": -1.0}, axes={"F": (0, 1, 3)})
    exc = info.value
    assert 400 <= exc.status < 500
    assert "Omega" in str(exc) and "Omega" in str(exc.problem)
    with pytest.raises(ProblemError) as info:
        client.submit("lyapunov", params={"nonsense": 1.0}, axes={"F": (0, 1, 3)})
    assert "nonsense" in str(info.value)
    with pytest.raises(ProblemError) as info:
        client.job("no-such-job").status()
    assert info.value.status == 404


def test_bearer_token(server_factory, tmp_path):
    """A server started with --token: the client without it gets the 401 problem, with it everything works."""
    secret = "rayduff-test-token"
    server = server_factory(args=["--token", secret])
    with Client(server.url, token="") as anonymous, pytest.raises(ProblemError) as info:
        anonymous.processes()
    assert info.value.status == 401
    with Client(server.url, token=secret) as c:
        job = c.submit("lyapunov", axes={"F": (0, 1, 3)}, **QUICK)
        job.wait(timeout=120)
        assert job.dataset()["lle"].shape == (3,)
        assert job.plot()[:4] == b"\x89PNG"


class Recording(httpx.HTTPTransport):
    """The real transport, recording (method, path, status, Retry-After) of every answer."""

    def __init__(self):
        super().__init__()
        self.answers: list[tuple[str, str, int, str | None]] = []

    def handle_request(self, request):
        response = super().handle_request(request)
        self.answers.append((request.method, request.url.path, response.status_code, response.headers.get("retry-after")))
        return response


#: A job of a few seconds on two workers (64 points x 3000 periods).
SLOW = {"transient_periods": 1000, "periods": 2000, "check": "none", "chunk_points": 16}


def test_retries_past_a_small_queue_limit(server_factory):
    """Against a server that takes one job at a time (--max-queued-jobs 1): a second job is
    answered 429 with Retry-After, retried after it, and accepted once the first has ended;
    a client whose budget is smaller than Retry-After waits only its budget, tries once more and gives
    up with a clear error."""
    from datetime import datetime

    from rayduff import ServerBusy

    server = server_factory(args=["--max-queued-jobs", "1"])
    with Client(server.url) as plain:
        first = plain.submit("lyapunov", axes={"F": (0, 0.3, 64)}, **SLOW)
    transport = Recording()
    with Client(server.url, transport=transport, retries=6, retry_wait=150) as client:
        t0 = time.monotonic()
        # fresh: the same request as the first, computed again (not served from its stored result)
        second = client.submit("lyapunov", axes={"F": (0, 0.3, 64)}, fresh=True, **SLOW)
        elapsed = time.monotonic() - t0
        posts = [a for a in transport.answers if a[0] == "POST"]
        assert posts[0][2] == 429 and posts[-1][2] == 201, posts  # refused first, accepted in the end
        assert all(status == 429 for _, _, status, _ in posts[:-1])
        asked = sum(float(after) for _, _, _, after in posts[:-1])
        assert asked > 0 and elapsed >= asked  # it waited what each answer asked
        ended = datetime.fromisoformat(client.job(first.id).status()["finished"].replace("Z", "+00:00"))
        created = datetime.fromisoformat(second.status()["created"].replace("Z", "+00:00"))
        assert created >= ended.replace(microsecond=0)  # accepted only once the queue had room
    # a long job holds the one place now: a budget below Retry-After gives up after it. DESIGN
    # CHOICE: duration fixed and 256 points: the second job, adaptive, may have ended already
    # (its settled points stop long before SLOW's periods, which are only upper bounds)
    with Client(server.url) as c:
        c.job(second.id).wait()
        holder = c.submit("lyapunov", axes={"F": (0, 0.3, 256)}, fresh=True,
                          **{**SLOW, "duration": "fixed", "transient_periods": 20000, "periods": 20000})
    with Client(server.url, retries=3, retry_wait=1) as impatient, pytest.raises(ServerBusy) as info:
        t0 = time.monotonic()
        impatient.submit("lyapunov", axes={"F": (0, 1, 3)}, **QUICK)
    # the budget (1 s, below Retry-After) is one wait cut to it, then one last try (rayduff/retrying.py)
    assert time.monotonic() - t0 < 5 and info.value.tries == 2 and info.value.status == 429
    text = str(info.value)
    assert "429" in text and "What to do" in text and "--max-queued-jobs" in text
    with Client(server.url, retries=0) as once, pytest.raises(ProblemError) as info:
        once.submit("lyapunov", axes={"F": (0, 1, 3)}, **QUICK)
    assert info.value.status == 429
    with Client(server.url) as c:
        c.job(holder.id).cancel()


def test_jobs_walks_every_page(client):
    for f in (0.1, 0.2, 0.3, 0.4, 0.5):
        client.submit("lyapunov", axes={"F": (0, f, 2)}, **QUICK)
    everything = [j["jobID"] for j in httpx.get(f"{client.url}jobs", params={"limit": 1000}, timeout=30).json()["jobs"]]
    assert len(everything) >= 5
    transport = Recording()
    with Client(client.url, transport=transport) as paged:
        walked = [j["jobID"] for j in paged.jobs(page_size=2)]
        pages = [a for a in transport.answers if a[1] == "/jobs"]
        assert walked == everything
        assert len(pages) == -(-len(everything) // 2)  # every page, each once
        assert [j["jobID"] for j in paged.jobs(limit=3, page_size=2)] == everything[:3]
