"""Faults of the data folder: an unwritable store root and a full one. The job fails with a
clear message naming the cause, the ledger stays intact (earlier jobs and their results
untouched, SQLite's integrity check passes), and the service keeps answering.

* unwritable: the store root's parent is a regular file (works as root too, where
  permission bits do not stop anything);
* full: the store root is a 2 MiB tmpfs (needs mount privileges; skipped without them),
  and a trajectory job far larger than that fills it (ENOSPC).
"""

from __future__ import annotations

import sqlite3
import subprocess
import warnings

import httpx
import numpy as np
import pytest
import rayduff_kernels as rk
import xarray as xr

from conftest import run_job, submit, wait_job

pytestmark = pytest.mark.timeout(240)

SMALL = {"axes": {"F": {"start": 0.0, "stop": 2.0, "num": 6}}, "options": {"transient_periods": 20, "periods": 30}}
# the same, computed anew rather than served from the stored result of SMALL (service/result_cache.py)
FRESH_SMALL = {**SMALL, "options": {**SMALL["options"], "fresh": True}}


def direct_small():
    return rk.simulate({"F": np.linspace(0.0, 2.0, 6)}, rk.ScanOptions(transient_periods=20, periods=30, samples=1))


def check_small(url, job_id):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()
    ref = direct_small()
    for name in ("lle", "lle2", "regime", "period", "escape_time"):
        np.testing.assert_array_equal(ds[name].values, ref[name], err_msg=name)


def ledger_intact(data_dir) -> None:
    with sqlite3.connect(data_dir / "ledger.sqlite") as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_unwritable_store_root(server_factory, tmp_path):
    data = tmp_path / "data"
    blocker = tmp_path / "stores"
    server = server_factory(data, workers=1, args=["--store-root", str(blocker / "jobs")])
    url = server.url
    ok = run_job(url, "lyapunov", SMALL)  # the folder is writable at first

    # now the store root cannot be written: its parent is a regular file
    import shutil

    shutil.move(str(blocker), str(tmp_path / "stores-aside"))
    blocker.write_text("not a folder\n")
    bad = submit(url, "lyapunov", SMALL)
    info = wait_job(url, bad, timeout=60)
    assert info["status"] == "failed", info
    assert info["message"].startswith(f"could not write the result store under {blocker / 'jobs'}"), info
    assert "Error" in info["message"]  # the OS error's name, e.g. NotADirectoryError / FileExistsError

    # the service keeps answering; the ledger is intact and still knows the earlier job
    assert httpx.get(f"{url}/health").status_code == 200
    jobs = {j["jobID"]: j["status"] for j in httpx.get(f"{url}/jobs").json()["jobs"]}
    assert jobs == {ok: "successful", bad: "failed"}
    ledger_intact(data)

    # put the folder back: the earlier result is as it was, and new jobs run again
    blocker.unlink()
    shutil.move(str(tmp_path / "stores-aside"), str(blocker))
    check_small(url, ok)
    check_small(url, run_job(url, "lyapunov", FRESH_SMALL))


@pytest.fixture
def small_tmpfs(tmp_path):
    mnt = tmp_path / "tmpfs"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip() or r.returncode}); full-disk test needs it")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_full_store_root(server_factory, tmp_path, small_tmpfs):
    data = tmp_path / "data"
    server = server_factory(data, workers=1, args=["--store-root", str(small_tmpfs / "jobs")])
    url = server.url
    ok = run_job(url, "lyapunov", SMALL)

    # 4 bounded orbits from rest x 200 periods x 1000 points x (t, x, v): ~19 MB (hardly compressible), far
    # more than the 2 MiB there
    big = submit(url, "trajectory", {"params": {"x0": 0.0, "v0": 0.0}, "axes": {"F": {"values": [0.02, 0.05, 0.08, 0.1]}},
                                     "options": {"periods": 200, "points_per_period": 1000}})
    info = wait_job(url, big, timeout=120)
    assert info["status"] == "failed", info
    assert "No space left on device" in info["message"], info
    assert "retries" in info["message"]

    assert httpx.get(f"{url}/health").status_code == 200
    assert httpx.get(f"{url}/jobs/{ok}").json()["status"] == "successful"
    ledger_intact(data)
    check_small(url, ok)  # the earlier result is untouched
    # dismissing the failed job frees its space; the service computes again
    assert httpx.delete(f"{url}/jobs/{big}").json()["status"] == "dismissed"
    check_small(url, run_job(url, "lyapunov", FRESH_SMALL))
