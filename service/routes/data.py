"""A job's data for the web page's figures: ``GET /jobs/{jobID}/data`` (a JSON manifest) and
``GET /jobs/{jobID}/data/{name}`` (one array's values as raw little-endian bytes).

The manifest lists the store's dimensions (name → size), its coordinates with their values and
attributes (``long_name``, ``units``, CF flags), its data variables with dimensions, shape, dtype,
attributes (``flag_values``/``flag_meanings`` among them) and fill value, the global attributes,
and the job's status with its levels. An array's route answers its stored values, exactly as
stored (no decoding: an integer variable keeps its dtype and its reserved fill value, which the
manifest names), C order, with ``Rayduff-Dtype`` (numpy's name: ``float64``, ``int8``, ...) and
``Rayduff-Shape`` (``24,24``; empty for a scalar) headers.

DESIGN CHOICE (docs/architecture.md, "The web page's explorer"): a compact route of our own
rather than a zarr v3 reader in the browser: the page gets one array in one request (a zarr
reader fetches one key per chunk and needs a codec pipeline in JavaScript, a dependency to vendor
and keep), the route honours the service's authentication like every job route, and it presents
a running refined map exactly as the plot route does.

While the job runs the store is read as it stands: a chunk not written yet reads as its fill
value. A refined map (``levels`` in its statusInfo) with a level done is presented on that level's
lattice (:meth:`worker.kind_support.base.Kind.preview`, the plot route's view); ``?level=k`` asks
for level k's view (done, or the job finished), so that a page that read the manifest at level k
reads every array of that same lattice even after the job moved on.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import OrderedDict
from typing import Annotated, Any, Optional

import numpy as np
import xarray as xr
from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, Response
from starlette.concurrency import run_in_threadpool

from service.ledger import Job
from service.problems import Problem
from service.schemas import problem_responses
from worker.spec import ScanSpec

from .common import get_job, state

__all__ = ["router"]

log = logging.getLogger("rayduff.service")
router = APIRouter(tags=["results"], responses=problem_responses(404, 422))

#: Most elements of a coordinate written into the manifest's JSON (a 1-D axis is far smaller; a
#: larger coordinate, such as a trajectory's time, is read through the array route instead).
MAX_INLINE = 100_000

LEVEL = Query(ge=1, le=64, description=(
    "a refined map's level (1: the coarsest) whose lattice to present; default: the levels done "
    "(the whole map once the job finished)"))


def _json_value(value: Any) -> Any:
    """An attribute or value as JSON: numpy scalars and arrays as numbers and lists, NaN and
    infinities as null (JSON has neither)."""
    if isinstance(value, np.ndarray):
        return [_json_value(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


def _level(job: Job, asked: int | None) -> int | None:
    """The level whose lattice to present (None: the whole store as it stands)."""
    if not job.levels:
        if asked is not None:
            raise Problem(422, f"level: job {job.id} is not a refined map; it has no levels", type="invalid-input",
                          field="level")
        return None
    if job.status == "successful":
        return None if asked is None or asked >= job.levels else asked
    done = job.level or 0
    if asked is None:
        return done or None
    if asked > done:
        raise Problem(404, f"level: level {asked} of job {job.id} is not done yet ({done} of {job.levels} are)",
                      type="result-not-ready", field="level", status_of_job=job.status)
    return asked


def _dataset(request: Request, job_id: str, asked: int | None):
    """(job, the dataset to present undecoded, the level it is on or None)."""
    job = get_job(request, job_id)
    if job.status == "dismissed":
        raise Problem(404, f"job {job_id} was dismissed; its data are gone", type="no-such-job", field="jobID")
    if job.status == "failed":
        raise Problem(404, f"job {job_id} failed; it has no data ({job.message})", type="result-not-ready",
                      status_of_job=job.status)
    level = _level(job, asked)
    store = state(request).executor.store(job_id)
    if not store.has_template():
        raise Problem(404, f"job {job_id} is {job.status}; its store is not written yet", type="result-not-ready",
                      status_of_job=job.status)
    ds = _FINISHED.get((job_id, level)) if job.status == "successful" else None
    if ds is not None:
        return job, ds, level
    # undecoded: every value exactly as stored, integers with their reserved fill value
    ds = xr.open_zarr(store.zarr_store(read_only=True), consolidated=True, zarr_format=3, mask_and_scale=False,
                      decode_times=False)
    if level is not None:
        spec = ScanSpec.from_json(job.spec)
        view = spec.kind_obj.preview(spec, ds, level)
        ds = view if view is not None else ds
    if job.status == "successful":
        _FINISHED.put((job_id, level), ds)
    return job, ds, level


class _Recent:
    """The datasets of the last few finished jobs read, opened once: a page reads a job's
    manifest and then each of its arrays, one request each, and opening a store (its
    consolidated metadata) costs more than reading a small array. A finished job's store never
    changes (until it is dismissed, which the ledger says first), so nothing goes stale."""

    def __init__(self, size: int):
        self.size = size
        self._items: OrderedDict[tuple, Any] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key):
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        return None

    def put(self, key, ds) -> None:
        with self._lock:
            self._items[key] = ds
            while len(self._items) > self.size:
                self._items.popitem(last=False)


_FINISHED = _Recent(16)


def _variable_entry(var) -> dict[str, Any]:
    attrs = dict(var.attrs)
    fill = var.encoding.get("_FillValue", attrs.pop("_FillValue", None))
    if fill is None:
        fill = var.encoding.get("fill_value")
    return {"dims": list(var.dims), "shape": list(var.shape), "dtype": str(var.dtype), "attrs": _json_value(attrs),
            "fill_value": _json_value(fill)}


def manifest(request: Request, job_id: str, asked: int | None) -> dict[str, Any]:
    job, ds, level = _dataset(request, job_id, asked)
    coords = {}
    for name, c in ds.coords.items():
        entry = _variable_entry(c)
        if c.size <= MAX_INLINE:
            entry["values"] = _json_value(np.asarray(c.values))
        coords[name] = entry
    return {
        "jobID": job.id, "kind": job.kind, "status": job.status, "level": level, "levels": job.levels or None,
        "levels_done": (job.levels if job.status == "successful" else job.level) if job.levels else None,
        "dims": {d: int(n) for d, n in ds.sizes.items()},
        "coords": coords,
        "variables": {name: _variable_entry(v) for name, v in ds.data_vars.items()},
        "attrs": _json_value(dict(ds.attrs)),
    }


def array_bytes(request: Request, job_id: str, name: str, asked: int | None) -> tuple[bytes, str, tuple[int, ...]]:
    _, ds, _ = _dataset(request, job_id, asked)
    if name not in ds.variables:
        raise Problem(404, f"job {job_id} has no variable or coordinate {name!r}", type="not-found", field="name")
    values = np.ascontiguousarray(ds[name].values)
    if values.dtype.kind not in "biuf":
        raise Problem(422, f"{name!r} is of type {values.dtype}, not numbers; it is in the manifest's values",
                      type="invalid-input", field="name")
    values = values.astype(values.dtype.newbyteorder("<"), copy=False)
    return values.tobytes(), values.dtype.name, values.shape


@router.get("/jobs/{jobID}/data", summary=(
    "the job's data for the web page: dimensions, coordinates with their values and attributes, variables "
    "with dimensions, dtype, attributes and fill value, global attributes (while the job runs: as stored so far)"))
async def data_manifest(request: Request, jobID: str, level: Annotated[Optional[int], LEVEL] = None) -> JSONResponse:
    body = await run_in_threadpool(manifest, request, jobID, level)
    return JSONResponse(body, headers={"Cache-Control": "no-store"})


@router.get("/jobs/{jobID}/data/{name}", response_class=Response, summary=(
    "one variable or coordinate of the job's data: its stored values, raw little-endian bytes in C order, "
    "dtype and shape in the Rayduff-Dtype and Rayduff-Shape headers"),
            responses={200: {"content": {"application/octet-stream": {}}}})
async def data_array(request: Request, jobID: str, name: str,
                     level: Annotated[Optional[int], LEVEL] = None) -> Response:
    data, dtype, shape = await run_in_threadpool(array_bytes, request, jobID, name, level)
    return Response(data, media_type="application/octet-stream", headers={
        "Rayduff-Dtype": dtype, "Rayduff-Shape": ",".join(str(n) for n in shape), "Cache-Control": "no-store",
        "Access-Control-Expose-Headers": "Rayduff-Dtype, Rayduff-Shape"})
