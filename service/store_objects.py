"""One key of a job's result store served as an HTTP object: validators (``ETag``,
``Last-Modified``), conditional requests (``If-None-Match`` / ``If-Modified-Since`` → 304), byte
ranges (``Range`` → 206, 416 for a range outside the object), ``HEAD`` from the object's
metadata, and a caching policy by the job's state (:func:`cache_control`).

* A local store's file is served by Starlette's :class:`~starlette.responses.FileResponse`
  (Range, multipart ranges, ``If-Range``, ``ETag``/``Last-Modified`` from the file's ``stat``,
  ``HEAD`` without opening the file; Starlette >= 0.39); this module adds only what it lacks,
  the 304 of a conditional request, and words a bad range as a problem.
* An object store's object (``s3://`` and any other fsspec file system) is described by the
  store's own metadata (``fs.info``: its size, its ``ETag`` where the store keeps one, else one
  made from its size and modification time) and read by ranged reads (``fs.cat_file(path,
  start, end)``), 1 MiB at a time, so that neither a large object nor a range of it is ever held
  whole in memory.

DESIGN CHOICE: a successful job's store never changes again (its chunks are written once, its
``zarr.json`` last, by :meth:`worker.store.JobStore.mark_finished`), so every key of it is
``immutable`` for a year; a running or failed job's keys are ``no-cache`` (a cache keeps them
but asks each time, which the ``ETag`` makes a 304). ``public`` where the service has no token;
``private`` where it has one: a shared cache (a lab's proxy) must not hand one token holder's
result to a client without the token.
"""

from __future__ import annotations

import hashlib
import os
import stat
from collections.abc import AsyncIterator
from datetime import datetime, timezone
from email.utils import formatdate, parsedate_to_datetime
from typing import Any

from fastapi import Request
from fastapi.responses import FileResponse, Response, StreamingResponse
from starlette.concurrency import run_in_threadpool

from service.problems import Problem
from worker.store import JobStore

__all__ = ["serve_object", "cache_control", "parse_range", "IMMUTABLE_AGE"]

#: How long a finished job's keys may be kept without asking (a year, RFC 9111's customary "never").
IMMUTABLE_AGE = 31_536_000
#: Bytes of an object-store object read (and sent) at a time.
BLOCK = 2**20


def cache_control(job_status: str, *, authenticated: bool) -> str:
    """The ``Cache-Control`` of a store key of a job in ``job_status`` (see the module's design choice)."""
    if job_status != "successful":
        return "no-cache"
    return f"{'private' if authenticated else 'public'}, max-age={IMMUTABLE_AGE}, immutable"


def parse_range(header: str | None, size: int) -> tuple[int, int] | None:
    """The one byte range ``[start, end)`` that ``header`` asks of an object of ``size`` bytes, or
    None where the whole object is to be sent (no ``Range``, another unit, several ranges).
    A 416 problem for a range that lies outside the object; a 400 problem for a malformed one."""
    if header is None:
        return None
    unit, _, spec = header.partition("=")
    if unit.strip().lower() != "bytes":
        return None  # RFC 9110 14.2: a range unit the server does not know is ignored
    if "," in spec:
        return None  # several ranges: the whole object (RFC 9110 allows it; zarr asks one at a time)
    first, dash, last = spec.strip().partition("-")
    if not dash or not (first.isdigit() or last.isdigit()) or (first and not first.isdigit()) \
            or (last and not last.isdigit()):
        raise Problem(400, f"Range: malformed byte range {header!r}; expected bytes=FIRST-LAST, bytes=FIRST- or "
                           "bytes=-SUFFIX", type="invalid-input", field="Range")
    if not first:  # bytes=-N: the last N bytes
        suffix = int(last)
        if suffix == 0 or size == 0:
            raise _unsatisfiable(header, size)
        return max(0, size - suffix), size
    start = int(first)
    end = min(int(last) + 1, size) if last else size
    if start >= size or (last and int(last) < start):
        raise _unsatisfiable(header, size)
    return start, end


def _unsatisfiable(header: str, size: int) -> Problem:
    return Problem(416, f"Range: {header!r} lies outside the object's {size} bytes", type="range-not-satisfiable",
                   field="Range", headers={"Content-Range": f"bytes */{size}"})


def _etag_matches(if_none_match: str, etag: str) -> bool:
    """RFC 9110 13.1.2: weak comparison of ``etag`` with each tag of ``If-None-Match`` (``*``: any)."""
    if if_none_match.strip() == "*":
        return True
    ours = etag.removeprefix("W/")
    return any(tag.strip().removeprefix("W/") == ours for tag in if_none_match.split(","))


def not_modified(request: Request, etag: str, last_modified: float | None) -> bool:
    """True where the request's conditions say the client holds this version (RFC 9110 13.2.2:
    ``If-None-Match`` decides where it is given; else ``If-Modified-Since``)."""
    if request.method not in ("GET", "HEAD"):
        return False
    inm = request.headers.get("if-none-match")
    if inm is not None:
        return _etag_matches(inm, etag)
    ims = request.headers.get("if-modified-since")
    if ims is None or last_modified is None:
        return False
    try:
        since = parsedate_to_datetime(ims)
    except (TypeError, ValueError):
        return False  # an invalid date is ignored (RFC 9110 13.1.3)
    if since.tzinfo is None:
        since = since.replace(tzinfo=timezone.utc)
    return int(last_modified) <= since.timestamp()


def _not_modified_response(headers: dict[str, str]) -> Response:
    # RFC 9110 15.4.5: a 304 carries the validators and Cache-Control a 200 would have carried
    return Response(status_code=304, headers=headers)


# ---------------------------------------------------------------------- local file
async def _local(request: Request, path: str, media_type: str, headers: dict[str, str]) -> Response:
    try:
        st = await run_in_threadpool(os.stat, path)
    except OSError:
        st = None
    if st is None or not stat.S_ISREG(st.st_mode):
        raise FileNotFoundError(path)
    response = FileResponse(path, media_type=media_type, headers=headers, stat_result=st)
    validators = {k: response.headers[k] for k in ("etag", "last-modified")}
    if not_modified(request, response.headers["etag"], st.st_mtime):
        return _not_modified_response({**headers, **validators})
    parse_range(request.headers.get("range"), st.st_size)  # its problems are ours; FileResponse serves the range
    return response


# ---------------------------------------------------------------------- object store
def _object_meta(info: dict[str, Any]) -> tuple[int, str, float | None]:
    """An object's size, ETag and modification time from fsspec's ``info`` (an object store's own
    ETag where it keeps one: S3's is the MD5 of the content, or of its parts)."""
    size = int(info["size"])
    modified = None
    for name in ("LastModified", "last_modified", "mtime", "created"):
        value = info.get(name)
        if isinstance(value, datetime):
            modified = (value if value.tzinfo else value.replace(tzinfo=timezone.utc)).timestamp()
        elif isinstance(value, (int, float)):
            modified = float(value)
        if modified is not None:
            break
    etag = info.get("ETag") or info.get("etag")
    if etag:
        etag = etag if etag.startswith(('"', 'W/"')) else f'"{etag}"'
    else:
        etag = '"' + hashlib.md5(f"{info.get('name')}-{size}-{modified}".encode(), usedforsecurity=False).hexdigest() + '"'
    return size, etag, modified


async def _remote(request: Request, store: JobStore, path: str, media_type: str, headers: dict[str, str]) -> Response:
    try:
        info = await run_in_threadpool(store.fs.info, path)
    except (OSError, ValueError) as exc:
        raise FileNotFoundError(path) from exc
    if info.get("type") != "file":
        raise FileNotFoundError(path)
    size, etag, modified = _object_meta(info)
    validators = {"ETag": etag, "Accept-Ranges": "bytes"}
    if modified is not None:
        validators["Last-Modified"] = formatdate(modified, usegmt=True)
    out = {**headers, **validators}
    if not_modified(request, etag, modified):
        return _not_modified_response(out)
    wanted = parse_range(request.headers.get("range"), size)
    if_range = request.headers.get("if-range")
    if wanted is not None and if_range is not None and if_range.strip() != etag:
        wanted = None  # If-Range of another version: the whole (current) object (RFC 9110 13.1.5)
    start, end = wanted or (0, size)
    out["Content-Length"] = str(end - start)
    status = 200
    if wanted is not None:
        status = 206
        out["Content-Range"] = f"bytes {start}-{end - 1}/{size}"
    if request.method == "HEAD":
        return Response(status_code=status, headers=out, media_type=media_type)

    async def blocks() -> AsyncIterator[bytes]:
        at = start
        while at < end:
            upto = min(at + BLOCK, end)
            # keywords: s3fs takes version_id second (cat_file(path, version_id=None, start=None, end=None))
            yield await run_in_threadpool(lambda: store.fs.cat_file(path, start=at, end=upto))
            at = upto

    return StreamingResponse(blocks(), status_code=status, headers=out, media_type=media_type)


async def serve_object(request: Request, store: JobStore, key: str, media_type: str, headers: dict[str, str]) -> Response:
    """The response for ``key`` (a valid key, :func:`worker.store.valid_store_key`) of ``store``'s
    result; ``FileNotFoundError`` where it has no such object (a folder, or not written yet)."""
    path = f"{store.result_path}/{key}"
    if store.local:
        return await _local(request, path, media_type, headers)
    return await _remote(request, store, path, media_type, headers)
