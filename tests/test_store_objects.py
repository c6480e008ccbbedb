"""Must show 7 (issue 23), in-process: a job's store key as an HTTP object, on a local store (Starlette's
FileResponse) and on an object store (fsspec's ``memory://``, the code path of ``s3://``): exactly
the bytes a ``Range`` asks (206), 416 for a range outside the object, 400 for a malformed one,
``ETag`` + ``If-None-Match`` → 304, ``Last-Modified`` + ``If-Modified-Since`` → 304, ``HEAD`` from
the object's size, and ``Cache-Control`` by the job's state.

The objects are bytes this test writes (random, so no range of them equals another), read back
through the route; no server, no cluster (a TestClient without the app's lifespan).
"""

from __future__ import annotations

import secrets
import uuid
from email.utils import formatdate

import numpy as np
import pytest
from fastapi.testclient import TestClient

from conftest import NoCompute
from service.app import create_app
from service.config import Settings
from service.store_objects import IMMUTABLE_AGE, parse_range
from service.problems import Problem

pytestmark = pytest.mark.timeout(120)

KEY = "lle/c/0/0"
DATA = np.random.default_rng(23).integers(0, 256, 3 * 2**20 + 17, dtype=np.uint8).tobytes()  # over 1 MiB blocks


@pytest.fixture(params=["local", "object store"])
def served(request, tmp_path):
    """(client, url of KEY, ledger) for a job whose store holds DATA at KEY."""
    extra = {} if request.param == "local" else {"store_root": f"memory://rayduff-{uuid.uuid4().hex}/jobs"}
    settings = Settings(data_dir=str(tmp_path), **extra)
    executor = NoCompute(settings)
    app = create_app(settings, executor=executor)
    job_id = secrets.token_hex(16)
    ledger = app.state.rayduff.ledger
    ledger.create(job_id, "lyapunov", {}, 1)
    store = executor.store(job_id)
    store.fs.makedirs(f"{store.result_path}/lle/c/0", exist_ok=True)
    store.fs.pipe_file(f"{store.result_path}/{KEY}", DATA)
    store.fs.pipe_file(f"{store.result_path}/zarr.json", b'{"zarr_format": 3}')
    return TestClient(app), f"/jobs/{job_id}/zarr/{KEY}", ledger, job_id


def test_ranges_are_exactly_those_bytes(served):
    client, url, _, _ = served
    size = len(DATA)
    for header, (start, end) in {"bytes=0-0": (0, 1), "bytes=1000-1999": (1000, 2000),
                                 "bytes=1048570-2097160": (1048570, 2097161),  # across the 1 MiB blocks
                                 "bytes=-100": (size - 100, size), f"bytes={size - 5}-": (size - 5, size),
                                 f"bytes=10-{size + 999}": (10, size)}.items():
        r = client.get(url, headers={"Range": header})
        assert r.status_code == 206, (header, r.status_code, r.text[:200])
        assert r.content == DATA[start:end], header
        assert r.headers["content-range"] == f"bytes {start}-{end - 1}/{size}", header
        assert int(r.headers["content-length"]) == end - start
    whole = client.get(url)
    assert whole.status_code == 200 and whole.content == DATA and whole.headers["accept-ranges"] == "bytes"


@pytest.mark.parametrize("header, status", [(f"bytes={len(DATA)}-", 416), (f"bytes={len(DATA) + 10}-{len(DATA) + 20}", 416),
                                            ("bytes=-0", 416), ("bytes=5-3", 416), ("bytes=a-b", 400),
                                            ("bytes=-", 400)])
def test_a_bad_range_is_a_problem(served, header, status):
    client, url, _, _ = served
    r = client.get(url, headers={"Range": header})
    assert r.status_code == status, (r.status_code, r.text)
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == "Range"
    if status == 416:
        assert r.headers["content-range"] == f"bytes */{len(DATA)}"


def test_etag_if_none_match_and_last_modified(served):
    client, url, _, _ = served
    first = client.get(url)
    etag, modified = first.headers["etag"], first.headers["last-modified"]
    assert etag.startswith('"') and etag.endswith('"')
    again = client.get(url, headers={"If-None-Match": etag})
    assert again.status_code == 304 and again.content == b""
    assert again.headers["etag"] == etag and again.headers["cache-control"] == first.headers["cache-control"]
    assert client.get(url, headers={"If-None-Match": f'"other", W/{etag}'}).status_code == 304  # weak comparison
    assert client.get(url, headers={"If-None-Match": '"other"'}).status_code == 200
    assert client.get(url, headers={"If-Modified-Since": modified}).status_code == 304
    assert client.get(url, headers={"If-Modified-Since": formatdate(0, usegmt=True)}).status_code == 200
    # If-None-Match decides where both are given (RFC 9110 13.2.2)
    assert client.get(url, headers={"If-None-Match": '"other"', "If-Modified-Since": modified}).status_code == 200


def test_head_is_the_size_without_the_body(served):
    client, url, _, _ = served
    r = client.head(url)
    assert r.status_code == 200 and r.content == b""
    assert int(r.headers["content-length"]) == len(DATA) and r.headers["etag"] == client.get(url).headers["etag"]
    assert client.head(url, headers={"If-None-Match": r.headers["etag"]}).status_code == 304


def test_cache_control_by_the_job_state(served):
    client, url, ledger, job_id = served
    assert client.get(url).headers["cache-control"] == "no-cache"  # accepted
    ledger.transition(job_id, "running")
    assert client.get(url).headers["cache-control"] == "no-cache"
    ledger.transition(job_id, "successful")
    assert client.get(url).headers["cache-control"] == f"public, max-age={IMMUTABLE_AGE}, immutable"
    assert IMMUTABLE_AGE == 365 * 24 * 3600
    assert client.get(url.rsplit("/zarr/", 1)[0] + "/zarr").json() == {"zarr_format": 3}
    assert client.get(url.rsplit("/", 1)[0] + "/9").status_code == 404  # no such key
    assert client.get(url.rsplit("/", 2)[0]).status_code == 404  # a folder is no key


def test_with_a_token_a_finished_chunk_is_private(tmp_path):
    settings = Settings(data_dir=str(tmp_path), token="a-token-of-the-lab")
    app = create_app(settings, executor=NoCompute(settings))
    job_id = secrets.token_hex(16)
    ledger = app.state.rayduff.ledger
    ledger.create(job_id, "lyapunov", {}, 1)
    ledger.transition(job_id, "running")
    ledger.transition(job_id, "successful")
    store = NoCompute(settings).store(job_id)
    store.fs.makedirs(store.result_path, exist_ok=True)
    store.fs.pipe_file(f"{store.result_path}/zarr.json", b"{}")
    r = TestClient(app).get(f"/jobs/{job_id}/zarr", headers={"Authorization": "Bearer a-token-of-the-lab"})
    assert r.status_code == 200 and r.headers["cache-control"] == f"private, max-age={IMMUTABLE_AGE}, immutable"


def test_parse_range_alone():
    assert parse_range(None, 10) is None and parse_range("items=0-1", 10) is None
    assert parse_range("bytes=0-1,4-5", 10) is None  # several: the whole object
    assert parse_range("bytes=2-", 10) == (2, 10) and parse_range("bytes=-3", 10) == (7, 10)
    assert parse_range("bytes=-30", 10) == (0, 10)
    with pytest.raises(Problem) as bad:
        parse_range("bytes=10-", 10)
    assert bad.value.status == 416 and bad.value.headers == {"Content-Range": "bytes */10"}
