"""The Python client against a live server (the ``live_server`` fixture of tests/conftest.py)."""

from __future__ import annotations

import numpy as np
import pytest

from service import Client, JobFailed, ProblemError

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
