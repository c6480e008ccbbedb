"""Storage through fsspec: the data root is ``s3://bucket/prefix`` on a real S3-compatible
server (moto's server mode, a subprocess on 127.0.0.1 with dummy credentials).

The service gets the endpoint as ``--storage-options '{"endpoint_url": ...}'`` (or
``RAYDUFF_STORAGE_OPTIONS``); the workers receive the same options with every task. The
chunks land in the bucket (nothing under the local data folder but the ledger), and the
zarr route and the NetCDF download serve them: both read back equal to the kernels called
directly. Dismissal removes the job's objects but its ``dismissed`` marker.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import warnings

import httpx
import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk
from conftest import REPO, free_port, run_job, starts, wait_http

pytestmark = pytest.mark.timeout(300)

BUCKET = "rayduff-test"
PREFIX = "scans/v1"
AWS_ENV = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_SESSION_TOKEN": "testing",
           "AWS_DEFAULT_REGION": "us-east-1", "AWS_EC2_METADATA_DISABLED": "true"}
INPUTS = {"params": {"Omega": 1.1}, "axes": {"F": {"start": 0.0, "stop": 2.0, "num": 10}},
          "options": {"transient_periods": 20, "periods": 30, "chunk_points": 3, "duration": "fixed"}}
DIRECT_OPTIONS = rk.ScanOptions(transient_periods=20, periods=30, samples=1, duration="fixed")
COMPARED = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")


@pytest.fixture(scope="module")
@starts("live")
def s3_endpoint(tmp_path_factory):
    """``http://127.0.0.1:PORT`` of a moto S3 server (its own process), with the bucket made."""
    port = free_port()
    log = open(tmp_path_factory.mktemp("moto") / "moto.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
                            cwd=REPO, env={**os.environ, **AWS_ENV}, stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    log.close()
    endpoint = f"http://127.0.0.1:{port}"
    try:
        wait_http(endpoint + "/moto-api/", timeout=60, proc=proc)
        import s3fs

        s3fs.S3FileSystem(endpoint_url=endpoint, key="testing", secret="testing").mkdir(BUCKET)
        yield endpoint
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


def s3(endpoint):
    import s3fs

    return s3fs.S3FileSystem(endpoint_url=endpoint, key="testing", secret="testing", use_listings_cache=False)


def test_s3_store_root_end_to_end(server_factory, s3_endpoint, tmp_path, monkeypatch):
    for k, v in AWS_ENV.items():
        monkeypatch.setenv(k, v)
    options = json.dumps({"endpoint_url": s3_endpoint})
    data = tmp_path / "data"
    server = server_factory(data, env=AWS_ENV, args=["--store-root", f"s3://{BUCKET}/{PREFIX}",
                                                     "--storage-options", options])
    job_id = run_job(server.url, "lyapunov", INPUTS, timeout=150)

    # the chunks went to the bucket: one record per chunk, the zarr chunks of every variable
    fs = s3(s3_endpoint)
    base = f"{BUCKET}/{PREFIX}/{job_id}"
    records = [p for p in fs.find(f"{base}/chunks") if p.endswith(".json")]
    assert len(records) == 4, records
    assert fs.exists(f"{base}/result.zarr/zarr.json")
    assert len([p for p in fs.find(f"{base}/result.zarr/lle/c")]) == 4
    assert not (data / "jobs").exists()  # the local data folder holds only the ledger
    assert (data / "ledger.sqlite").is_file()

    # served from there: the zarr route and the NetCDF download, equal to the kernels called directly
    direct = rk.simulate({"Omega": 1.1, "F": np.linspace(0.0, 2.0, 10)}, DIRECT_OPTIONS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(f"{server.url}/jobs/{job_id}/zarr").load()
    r = httpx.get(f"{server.url}/jobs/{job_id}/result.nc", timeout=60)
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-netcdf"
    nc_path = tmp_path / "result.nc"
    nc_path.write_bytes(r.content)
    with xr.open_dataset(nc_path, engine="h5netcdf") as nc:
        nc = nc.load()
    for name in COMPARED:
        np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=f"zarr route: {name}")
        np.testing.assert_array_equal(nc[name].values, direct[name], err_msg=f"NetCDF: {name}")
    np.testing.assert_array_equal(ds["F"].values, np.linspace(0.0, 2.0, 10))
    assert ds.attrs["job_id"] == job_id and nc.attrs["job_id"] == job_id

    # the HTTP zarr route reads the same bytes as the bucket holds
    key = "lle/c/1"
    assert httpx.get(f"{server.url}/jobs/{job_id}/zarr/{key}").content == fs.cat_file(f"{base}/result.zarr/{key}")

    # dismissal removes the result and the records from the bucket
    assert httpx.delete(f"{server.url}/jobs/{job_id}").json()["status"] == "dismissed"
    assert not fs.exists(f"{base}/result.zarr/zarr.json")
    assert [p.rsplit("/", 1)[-1] for p in fs.find(base)] == ["dismissed"]
    assert httpx.get(f"{server.url}/jobs/{job_id}/zarr/zarr.json").status_code == 404


def test_storage_options_setting_is_json():
    from service.config import Settings

    s = Settings.from_env({"RAYDUFF_STORE_ROOT": "s3://b/p", "RAYDUFF_STORAGE_OPTIONS": '{"endpoint_url": "http://127.0.0.1:9"}'})
    assert s.storage_options_dict == {"endpoint_url": "http://127.0.0.1:9"}
    assert "endpoint_url" not in repr(s)  # options may hold secrets: not in the repr
    with pytest.raises(ValueError, match="storage_options"):
        Settings.from_env({"RAYDUFF_STORAGE_OPTIONS": "[1, 2]"})
    with pytest.raises(ValueError, match="storage_options"):
        Settings.from_env({"RAYDUFF_STORAGE_OPTIONS": "{nope"})
