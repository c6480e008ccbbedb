"""Must show 7 (issue 23), live: ``xr.open_zarr`` of a finished 512 x 512 job over HTTP, re-opened by a
client that revalidates what it holds (``If-None-Match`` with the ``ETag`` it was given): every
chunk request of the second read is answered 304, and the values are those of the first read; a
``Range`` request returns exactly those bytes of the chunk file in the job's store folder.

The revalidating client is fsspec's HTTP file system with its reads (``_cat_file``, what zarr's
FsspecStore calls for every key) done by httpx with an ETag cache, as a browser's or a caching
proxy's revalidation would be; the server sees conditional requests and answers 304 without a body.
"""

from __future__ import annotations

import httpx
import numpy as np
import pytest
import xarray as xr
from fsspec.implementations.http import HTTPFileSystem
from zarr.storage import FsspecStore

from conftest import run_job

pytestmark = pytest.mark.timeout(600)

N = 512
INPUTS = {"axes": {"F": {"start": 0.0, "stop": 1.0, "num": N}, "Omega": {"start": 0.8, "stop": 1.2, "num": N}},
          "options": {"duration": "fixed", "transient_periods": 1, "periods": 2, "warmup_periods": 0,
                      "check": "none", "sensitivity": False}}


class RevalidatingHTTP(HTTPFileSystem):
    """fsspec's HTTP file system whose reads revalidate: each body is kept with its ETag, and a
    read of the same URL and range again sends ``If-None-Match``; ``log`` lists (url, status)."""

    def __init__(self, cache: dict, log: list, **kw):
        super().__init__(asynchronous=True, **kw)
        self.etag_cache, self.log = cache, log
        self.client: httpx.AsyncClient | None = None  # made on zarr's event loop, at the first read

    async def _cat_file(self, url, start=None, end=None, **kw):
        headers = {}
        if start is not None or end is not None:
            headers["Range"] = f"bytes={start or 0}-{'' if end is None else end - 1}"
        held = self.etag_cache.get((url, headers.get("Range")))
        if held is not None:
            headers["If-None-Match"] = held[0]
        if self.client is None:
            self.client = httpx.AsyncClient(timeout=60)
        r = await self.client.get(url, headers=headers)
        self.log.append((url, r.status_code))
        if r.status_code == 304:
            return held[1]
        if r.status_code == 404:
            raise FileNotFoundError(url)
        r.raise_for_status()
        self.etag_cache[(url, headers.get("Range"))] = (r.headers["etag"], r.content)
        return r.content


def _open(url: str, cache: dict, log: list) -> xr.Dataset:
    store = FsspecStore(RevalidatingHTTP(cache, log), path=url, read_only=True)
    return xr.open_zarr(store, consolidated=True).load()


def test_a_finished_job_reopened_is_answered_304_and_ranges_are_exact(live_server, live_server_process):
    job_id = run_job(live_server, "lyapunov", INPUTS, timeout=500)
    url = f"{live_server}/jobs/{job_id}/zarr"
    cache: dict = {}
    first_log: list = []
    first = _open(url, cache, first_log)
    assert first.sizes["F"] == N and first.sizes["Omega"] == N
    # a chunk that holds only the fill value is not written (zarr's write_empty_chunks): 404, read as missing
    chunks = [u for u, status in first_log if "/c/" in u and status == 200]
    assert len(chunks) > 100 and {status for _, status in first_log} <= {200, 404}

    again_log: list = []
    again = _open(url, cache, again_log)
    again_chunks = [(u, s) for u, s in again_log if "/c/" in u and (u, None) in cache]
    assert sorted(u for u, _ in again_chunks) == sorted(chunks)  # every chunk read the first time is asked again ...
    assert {s for _, s in again_chunks} == {304}  # ... and each is answered 304
    xr.testing.assert_identical(first, again)
    # what the store holds on disk, read directly, is what both reads gave
    np.testing.assert_array_equal(xr.open_zarr(live_server_process.data_dir / "jobs" / job_id / "result.zarr")["lle"].values,
                                  first["lle"].values)

    # a finished job's chunk: immutable for a year; a range: exactly those bytes of the file in the store
    key = chunks[0].split("/zarr/", 1)[1]
    on_disk = (live_server_process.data_dir / "jobs" / job_id / "result.zarr" / key).read_bytes()
    r = httpx.get(f"{url}/{key}")
    assert r.headers["cache-control"] == "public, max-age=31536000, immutable" and r.content == on_disk
    lo, hi = len(on_disk) // 3, len(on_disk) // 3 + 99
    part = httpx.get(f"{url}/{key}", headers={"Range": f"bytes={lo}-{hi}"})
    assert part.status_code == 206 and part.content == on_disk[lo:hi + 1]
    assert part.headers["content-range"] == f"bytes {lo}-{hi}/{len(on_disk)}"
    assert httpx.get(f"{url}/{key}", headers={"Range": f"bytes={len(on_disk)}-"}).status_code == 416
    head = httpx.head(f"{url}/{key}")
    assert head.status_code == 200 and int(head.headers["content-length"]) == len(on_disk) and head.content == b""
