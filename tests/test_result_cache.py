"""Must show 4 (result cache): a request whose canonical form equals a successful job's is served
from that job's stored result, against live servers of this module's own.

* instant: the second job is successful in its creation response, and computed nothing (no
  chunk row of its own in the ledger; its store's files are the first one's, hard links of the
  same inodes, so no chunk record was written for it);
* identical: its values equal the first job's and the kernels' called directly;
* canonical: the same grid written another way (``values`` for ``start/stop/num``, defaults
  spelt out) is the same request; a different option is not;
* dismiss-safe both ways: dismissing the first leaves the second whole, and the reverse;
* fresh on request: ``options.fresh`` computes anew (and the result then serves later requests);
* a changed code hash misses: a server whose hashed code differs (an extra file among the hashed
  sources, by a wrapper that patches the list of code folders before the service starts) computes
  the same request again, on the same data folder; a server with the code as it is serves it again.
"""

from __future__ import annotations

import json
import os
import sys
import warnings

import httpx
import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk
from conftest import REPO, ServerProcess, starts, wait_job
from ledger_rows import chunk_rows
from service.ledger import Ledger
from worker.store import JobStore

pytestmark = pytest.mark.timeout(300)

SIM = {"transient_periods": 20, "periods": 30}
F = {"start": 0.0, "stop": 2.0, "num": 12}
INPUTS = {"params": {"Omega": 1.1}, "axes": {"F": F}, "options": {**SIM, "chunk_points": 4}}  # 3 chunks


def at(x0: float) -> dict:
    """INPUTS from the initial displacement ``x0``."""
    return {**INPUTS, "params": {**INPUTS["params"], "x0": x0}}


COMPARED = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")


def direct(**params) -> dict:
    """The kernels on the same grid (the lyapunov kind with SIM options computes exactly this)."""
    return rk.simulate({"F": np.linspace(0.0, 2.0, 12), "Omega": 1.1, **params}, rk.ScanOptions(**SIM, samples=1))


@pytest.fixture(scope="module")
@starts("live")
def server(tmp_path_factory):
    srv = ServerProcess(tmp_path_factory.mktemp("cache") / "data", workers=1)
    srv.start()
    try:
        yield srv
    finally:
        srv.stop()


def post(url: str, inputs: dict) -> dict:
    r = httpx.post(f"{url}/processes/lyapunov/execution", json={"inputs": inputs}, timeout=60)
    assert r.status_code == 201, r.text
    return r.json()


def computed(url: str, inputs: dict) -> str:
    info = post(url, inputs)
    assert info["status"] == "accepted" and "servedFrom" not in info, info
    assert wait_job(url, info["jobID"], timeout=120)["status"] == "successful"
    return info["jobID"]


def read(url: str, job_id: str) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()


def assert_kernels(ds: xr.Dataset, ref: dict) -> None:
    for name in COMPARED:
        np.testing.assert_array_equal(ds[name].values, ref[name], err_msg=name)


def files(data_dir, job_id: str) -> dict[str, os.stat_result]:
    base = data_dir / "jobs" / job_id
    return {str(p.relative_to(base)): p.stat() for p in base.rglob("*") if p.is_file()}


def test_served_at_once_identical_and_computing_nothing(server):
    url, data = server.url, server.data_dir
    first = computed(url, INPUTS)
    rows = chunk_rows(data, first)
    assert len(rows) == httpx.get(f"{url}/jobs/{first}").json()["chunks"] and all(r["computations"] == 1 for r in rows)

    info = post(url, INPUTS)  # the same request
    second = info["jobID"]
    assert second != first
    assert info["status"] == "successful" and info["progress"] == 100 and info["servedFrom"] == first, info
    assert any(link["rel"] == "via" and link["href"].endswith(f"/jobs/{first}") for link in info["links"])
    # nothing computed for it: no chunk row of its own, the first job's rows as they were
    assert chunk_rows(data, second) == []
    assert chunk_rows(data, first) == rows
    # its store is the first one's files (hard links: the same inodes), but for its own root metadata
    mine, theirs = files(data, second), files(data, first)
    assert set(mine) == set(theirs)
    for name in mine:
        same = (mine[name].st_ino, mine[name].st_dev) == (theirs[name].st_ino, theirs[name].st_dev)
        assert same == (name != "result.zarr/zarr.json"), name
    records = JobStore(str(data.resolve() / "jobs"), second).chunk_records()
    assert {c: [r["run"] for r in rs] for c, rs in records.items()} == {r["chunk"]: [r["record"]["run"]] for r in rows}

    # identical values: each other's, and the kernels'
    a, b = read(url, first), read(url, second)
    xr.testing.assert_identical(a.drop_attrs(deep=False), b.drop_attrs(deep=False))
    assert_kernels(b, direct())
    assert b.attrs["job_id"] == second and b.attrs["served_from"] == first and a.attrs["job_id"] == first
    assert "served_from" not in a.attrs
    assert json.loads(b.attrs["request"]) == json.loads(a.attrs["request"])
    # and its other outputs are its own
    nc = httpx.get(f"{url}/jobs/{second}/result.nc", timeout=120)
    assert nc.status_code == 200 and nc.headers["content-type"] == "application/x-netcdf"


def test_the_key_is_the_canonical_request(server):
    url = server.url
    first = computed(url, at(0.5))
    # the same grid as values, and defaults spelt out: the same request
    values = np.linspace(0.0, 2.0, 12).tolist()
    same = post(url, {"params": {"x0": 0.5, "lambda": 1.0, "Omega": 1.1},
                      "axes": {"F": {"values": values}}, "options": {**SIM, "chunk_points": 4, "warmup_periods": 20}})
    assert same["status"] == "successful" and same["servedFrom"] == first, same
    # another option (even one that only splits the work) or another parameter: computed
    for inputs in ({**at(0.5), "options": {**SIM, "chunk_points": 6}},
                   at(0.5000001)):
        computed(url, inputs)


def test_dismissing_either_leaves_the_other_whole(server):
    url, data = server.url, server.data_dir
    ref = direct(x0=0.25)
    inputs = at(0.25)
    # the first dismissed: the second keeps every value
    first = computed(url, inputs)
    second = post(url, inputs)["jobID"]
    assert httpx.delete(f"{url}/jobs/{first}", timeout=60).json()["status"] == "dismissed"
    assert not (data / "jobs" / first / "result.zarr").exists()
    assert_kernels(read(url, second), ref)
    # and a dismissed job serves nothing: the next identical request is served from the second
    third = post(url, inputs)
    assert third["status"] == "successful" and third["servedFrom"] == second, third
    # the served one dismissed: the one it was served from keeps every value
    assert httpx.delete(f"{url}/jobs/{third['jobID']}", timeout=60).json()["status"] == "dismissed"
    assert not (data / "jobs" / third["jobID"] / "result.zarr").exists()
    assert_kernels(read(url, second), ref)
    assert httpx.get(f"{url}/jobs/{second}/results").status_code == 200


def test_fresh_computes_anew(server):
    url, data = server.url, server.data_dir
    inputs = at(0.75)
    first = computed(url, inputs)
    fresh = computed(url, {**inputs, "options": {**inputs["options"], "fresh": True}})
    rows = chunk_rows(data, fresh)
    assert rows and all(r["computations"] == 1 for r in rows)
    assert {r["record"]["run"] for r in rows}.isdisjoint({r["record"]["run"] for r in chunk_rows(data, first)})
    assert_kernels(read(url, fresh), direct(x0=0.75))
    # fresh is not part of the key: the next plain request is served, from the newest result
    served = post(url, inputs)
    assert served["status"] == "successful" and served["servedFrom"] == fresh


# ---------------------------------------------------------------------- the code hash
#: runs `rayduff serve` after adding a folder to the hashed code (as an edit of the kernels would change it)
PATCHED = (
    "import sys; from pathlib import Path; import service.result_cache as rc; extra = Path(sys.argv.pop(1)); "
    "dirs = rc._package_dirs; rc._package_dirs = lambda: [*dirs(), extra]; "
    "from rayduff.cli import main; sys.exit(main(sys.argv[1:]))"
)


class PatchedServer(ServerProcess):
    def __init__(self, *args, extra_code, **kw):
        super().__init__(*args, **kw)
        self.extra_code = extra_code

    def command(self) -> list[str]:
        return [sys.executable, "-c", PATCHED, str(self.extra_code), *super().command()[3:]]


@pytest.mark.live
def test_a_changed_code_hash_misses(tmp_path):
    data = tmp_path / "data"
    extra = tmp_path / "extra_code"
    extra.mkdir()
    (extra / "tweak.py").write_text("STEP_FACTOR = 1.0  # stands for an edit of the numerics\n")
    inputs = at(0.125)

    server = ServerProcess(data, workers=1).start()
    try:
        first = computed(server.url, inputs)
        served = post(server.url, inputs)  # the same code: served
        assert served["servedFrom"] == first
    finally:
        server.stop()

    patched = PatchedServer(data, workers=1, extra_code=extra).start()
    try:
        again = computed(patched.url, inputs)  # other code: computed again, all of it
        rows = chunk_rows(data, again)
        assert rows and all(r["computations"] == 1 for r in rows)
        assert_kernels(read(patched.url, again), direct(x0=0.125))
        (extra / "tweak.py").write_text("STEP_FACTOR = 1.0\n")  # hashed once per process: no effect until restarted
        assert post(patched.url, inputs)["servedFrom"] == again
    finally:
        patched.stop()

    changed = PatchedServer(data, workers=1, extra_code=extra).start()  # the extra file's content changed
    try:
        computed(changed.url, inputs)
    finally:
        changed.stop()

    plain = ServerProcess(data, workers=1).start()  # the code as it is: its results serve again
    try:
        info = post(plain.url, inputs)
        # the newest successful job of the first code's key: the one served to it
        assert info["status"] == "successful" and info["servedFrom"] == served["jobID"], info
    finally:
        plain.stop()


def test_a_copy_on_an_fsspec_root(tmp_path):
    """On an fsspec data root (here memory://) the served store is a copy, with its own root
    metadata; removing either leaves the other."""
    import zarr

    root = f"memory://cache-{os.getpid()}"
    src, dst = JobStore(root, "a" * 32), JobStore(root, "b" * 32)
    group = zarr.open_group(src.zarr_store(), mode="w", zarr_format=3, attributes={"job_id": "a" * 32, "history": "made"})
    group.create_array("v", shape=(4,), chunks=(2,), dtype="f8")[:] = np.arange(4.0)
    zarr.consolidate_metadata(src.zarr_store())
    src.mark_done(0, {"run": "r0"})
    dst.link_result_from(src, {"job_id": "b" * 32, "served_from": "a" * 32}, history="served")
    copy = zarr.open_group(dst.zarr_store(read_only=True), mode="r", zarr_format=3)
    assert dict(copy.attrs) == {"job_id": "b" * 32, "served_from": "a" * 32, "history": "made\nserved"}
    np.testing.assert_array_equal(copy["v"][:], np.arange(4.0))
    assert dst.chunk_records() == {0: [{"run": "r0"}]}
    src.remove_all()
    np.testing.assert_array_equal(zarr.open_group(dst.zarr_store(read_only=True), mode="r")["v"][:], np.arange(4.0))
    with pytest.raises(FileExistsError):
        dst.link_result_from(src, {})
    dst.remove_all()


def test_a_ledger_written_before_gains_the_cache_columns(tmp_path):
    """A ledger made by the version before the cache (no cache_key, served_from, presentation)
    opens with them added; its jobs have no key, so nothing is ever served from them."""
    import sqlite3

    path = tmp_path / "old.sqlite"
    with sqlite3.connect(path) as db:
        db.executescript("""
            CREATE TABLE jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE, kind TEXT NOT NULL,
                status TEXT NOT NULL, spec TEXT NOT NULL, n_chunks INTEGER NOT NULL, planned INTEGER NOT NULL DEFAULT 0,
                message TEXT, created TEXT NOT NULL, started TEXT, finished TEXT, updated TEXT NOT NULL);
            INSERT INTO jobs (id, kind, status, spec, n_chunks, created, updated)
                VALUES ('0123456789abcdef0123456789abcdef', 'lyapunov', 'successful', '{}', 1, 't', 't');
        """)
    ledger = Ledger(path)
    try:
        job = ledger.get("0123456789abcdef0123456789abcdef")
        assert job.status == "successful" and job.cache_key is None and job.served_from is None
        assert job.presentation is None
        new = ledger.create("f" * 32, "lyapunov", {}, 1, cache_key="k", presentation={"response": "raw"})
        assert new.cache_key == "k" and new.presentation == {"response": "raw"}
        assert ledger.find_cached("k") is None  # not successful yet
        ledger.transition(new.id, "running")
        ledger.transition(new.id, "successful")
        assert ledger.find_cached("k").id == new.id
        served = ledger.create_served("e" * 32, "lyapunov", {}, 1, cache_key="k", served_from=new.id)
        assert served.status == "successful" and served.served_from == new.id and ledger.chunk_rows(served.id) == []
        ledger.transition(new.id, "dismissed")
        assert ledger.create_served("d" * 32, "lyapunov", {}, 1, cache_key="k", served_from=new.id) is None
        assert ledger.get("d" * 32) is None
    finally:
        ledger.close()
    indexes = {r[1] for r in sqlite3.connect(path).execute("PRAGMA index_list(jobs)")}
    assert "jobs_cache_key" in indexes
