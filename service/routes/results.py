"""A job's results: ``GET /jobs/{jobID}/results`` (links), the zarr store read-only over HTTP,
the NetCDF download and the PNG plot.

``/results`` presents the outputs the execute request asked for (all by default), as it asked:
``response: document`` (and when it said nothing) a JSON object of links, ``response: raw``
``204 No Content`` with one ``Link`` header per output (OGC /req/core/job-results-async-document,
/req/core/job-results-async-raw-ref). A failed job's ``/results`` is its failure: a problem whose
status and type say what failed (/req/core/job-results-failed, :func:`failure_problem`).

The zarr route serves keys of the job's store and nothing else: a key is plain path
segments (no ``..``, no absolute path, no backslash) under the store's own folder or prefix, so
nothing outside the store is reachable. Each key is an HTTP object with ``ETag``,
``Last-Modified``, ``Range`` and a caching policy by the job's state (:mod:`service.store_objects`). The root ``zarr.json`` carries the
consolidated metadata, so ``xr.open_zarr("http://HOST/jobs/ID/zarr")`` needs no listing.
"""

from __future__ import annotations

import logging
import os
import tempfile
from typing import Annotated, Optional

from fastapi import APIRouter, Query, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from starlette.background import BackgroundTask

from service.ledger import Job
from service.outputs import OUTPUTS
from rayduff_kernels.validation import InputError
from service.problems import Problem, from_input_error
from service.schemas import Link, Results, problem_responses
from service.store_objects import cache_control, serve_object
from worker.figures import render
from worker.spec import ScanSpec
from worker.store import valid_store_key

from .common import get_job, href, state

__all__ = ["router", "open_dataset", "ready_job", "successful", "results_response"]

log = logging.getLogger("rayduff.service")
router = APIRouter(tags=["results"], responses=problem_responses(422))


#: A failed job's message, as the executor writes it → the HTTP status and problem type of its
#: failure. DESIGN CHOICE: read from the message, the one record of the failure the ledger keeps
#: (its first words are fixed by service/executor.py's ``_fail`` calls); a message that fits none
#: is a failure of this server all the same (500 job-failed).
FAILURES: tuple[tuple[str, int, str, str], ...] = (
    # (message starts with, status, type, title)
    ("chunk ", 500, "computation-failed", "The computation failed"),
    ("could not write the result store", 500, "storage-failed", "The result could not be stored"),
    ("the job's request is no longer valid", 422, "invalid-input", "The request is not valid on this server any more"),
    ("the job was planned as", 422, "invalid-input", "The request is not valid on this server any more"),
)


def failure_problem(job: Job) -> Problem:
    """The problem ``GET /jobs/{jobID}/results`` answers for a failed job: status and type by
    what failed (OGC /req/core/job-results-failed), the job's message as the detail."""
    message = job.message or "the job failed"
    for prefix, status, kind, title in FAILURES:
        if message.startswith(prefix):
            break
    else:
        status, kind, title = 500, "job-failed", "The job failed"
    return Problem(status, f"job {job.id} failed: {message}", type=kind, title=title, status_of_job=job.status)


def ready_job(request: Request, job_id: str) -> Job:
    """The job ``job_id`` if it is successful; else the problem its results are (404 while it
    runs or once dismissed, its failure's problem if it failed)."""
    return successful(get_job(request, job_id))


def successful(job: Job) -> Job:
    """``job`` if it is successful; else the problem its results are (:func:`ready_job`)."""
    job_id = job.id
    if job.status == "successful":
        return job
    if job.status == "dismissed":
        raise Problem(404, f"job {job_id} was dismissed; its results are gone", type="no-such-job", field="jobID")
    if job.status == "failed":
        raise failure_problem(job)
    raise Problem(404, f"job {job_id} is {job.status} ({job.progress}% done); its results are not ready",
                  type="result-not-ready", status_of_job=job.status)


def _requested(job: Job) -> tuple[str, list[str]]:
    """The job's ``response`` ("document" when it gave none) and the ids of its requested outputs."""
    presentation = job.presentation or {}
    return presentation.get("response") or "document", list(presentation.get("outputs") or OUTPUTS)


@router.get("/jobs/{jobID}/results", response_model=Results, response_model_exclude_none=True,
            summary="the job's outputs by reference: a document of links (response=document), or Link headers (raw)",
            responses={204: {"description": "response=raw: one Link header per requested output, no body",
                             "headers": {"Link": {"description": "RFC 8288 links to the outputs", "schema": {"type": "string"}}}},
                       **problem_responses(404, 422, 500)})
def results(request: Request, jobID: str):
    return results_response(request, ready_job(request, jobID))


def results_response(request: Request, job: Job, more_links: tuple[Link, ...] = (),
                     headers: dict[str, str] | None = None) -> Response:
    """The results of the successful ``job`` as its execute request asked them presented: the
    document of links (200), or for ``response: raw`` one ``Link`` header per output (204);
    ``more_links`` after the outputs' own (in ``links``, or as ``Link`` headers), ``headers`` added.
    The answer of ``GET /jobs/{id}/results`` and of a synchronous execution alike."""
    response_form, ids = _requested(job)
    links = [Link(href=href(request, f"jobs/{job.id}/{OUTPUTS[i].path}"), rel=OUTPUTS[i].rel,
                  type=OUTPUTS[i].media_type, title=OUTPUTS[i].title) for i in ids]
    if response_form == "raw":
        titled = [*zip(ids, links), *((link.title, link) for link in more_links)]
        header = ", ".join(f'<{link.href}>; rel="{link.rel}"; type="{link.type}"; title="{t}"' for t, link in titled)
        return Response(status_code=204, headers={"Link": header, **(headers or {})})
    doc = Results(**dict(zip(ids, links)), links=[*links, *more_links])
    return JSONResponse(doc.model_dump(mode="json", exclude_none=True), headers=headers)


def open_dataset(request: Request, job_id: str):
    """The job's result as a lazy xarray Dataset read straight from its store."""
    return state(request).executor.store(job_id).open_dataset()


# ---------------------------------------------------------------------- zarr over HTTP
def _media_type(key: str) -> str:
    return "application/json" if key.rsplit("/", 1)[-1] == "zarr.json" else "application/octet-stream"


async def _serve_key(request: Request, job_id: str, key: str) -> Response:
    job = get_job(request, job_id)
    if job.status == "dismissed":
        raise Problem(404, f"job {job_id} was dismissed; its store is gone", type="no-such-job", field="jobID")
    if not valid_store_key(key):
        raise Problem(404, f"{key!r} is not a key of this store", type="not-found", field="key")
    st = state(request)
    headers = {"Cache-Control": cache_control(job.status, authenticated=st.settings.token is not None)}
    try:
        return await serve_object(request, st.executor.store(job_id), key, _media_type(key), headers)
    except FileNotFoundError as exc:  # a folder, or a store not written yet
        log.debug("zarr key %s/%s: %s", job_id, key, exc)
    raise Problem(404, f"no key {key!r} in the store of job {job_id}", type="not-found", field="key")


#: The zarr routes' answers besides 200 (service.store_objects).
_OBJECT_RESPONSES = {206: {"description": "the byte range the Range header asked for (Content-Range)"},
                     304: {"description": "not modified: If-None-Match names the object's ETag (or If-Modified-Since "
                                          "is not older than it)"},
                     **problem_responses(400, 404, 416)}


@router.get("/jobs/{jobID}/zarr", responses=_OBJECT_RESPONSES, summary="the store's root metadata (zarr.json)")
async def zarr_root(request: Request, jobID: str) -> Response:
    return await _serve_key(request, jobID, "zarr.json")


@router.head("/jobs/{jobID}/zarr", responses=_OBJECT_RESPONSES, summary="the store's root metadata, headers only")
async def zarr_root_head(request: Request, jobID: str) -> Response:
    return await _serve_key(request, jobID, "zarr.json")


@router.get("/jobs/{jobID}/zarr/{key:path}", responses=_OBJECT_RESPONSES, summary="one key of the job's zarr v3 store")
async def zarr_key(request: Request, jobID: str, key: str) -> Response:
    return await _serve_key(request, jobID, key or "zarr.json")


@router.head("/jobs/{jobID}/zarr/{key:path}", responses=_OBJECT_RESPONSES, summary="one key of the store, headers only")
async def zarr_key_head(request: Request, jobID: str, key: str) -> Response:
    return await _serve_key(request, jobID, key or "zarr.json")


# ---------------------------------------------------------------------- NetCDF, plot
@router.get("/jobs/{jobID}/result.nc", summary="the result as NetCDF-4 (h5netcdf)",
            response_class=FileResponse, responses={200: {"content": {"application/x-netcdf": {}}}, **problem_responses(404)})
def netcdf(request: Request, jobID: str) -> FileResponse:
    ready_job(request, jobID)
    ds = open_dataset(request, jobID)
    fd, path = tempfile.mkstemp(suffix=".nc", prefix=f"rayduff-{jobID}-")
    os.close(fd)
    try:
        ds.to_netcdf(path, engine="h5netcdf")
    except Exception:
        os.unlink(path)
        raise
    return FileResponse(path, media_type="application/x-netcdf", filename=f"rayduff-{ds.attrs.get('kind', 'scan')}-{jobID}.nc",
                        background=BackgroundTask(os.unlink, path))


@router.get("/jobs/{jobID}/plot.png", summary=(
    "a plot of the result (worker.figures.render: the kind's own plot), optionally with another job's branches "
    "or curves over it; of a running job whose result comes in levels (a refined map), the plot of its last level "
    "done, titled so"),
            response_class=Response, responses={200: {"content": {"image/png": {}}}, **problem_responses(404, 501)})
def plot(request: Request, jobID: str, overlay: Annotated[Optional[str], Query(description=(
        "id of a successful job drawn over this plot: a continuation job's branches over an amplitude or "
        "bifurcation plot (same continued parameter as the plot's axis, same fixed parameters), a "
        "bifurcation_curve job's curves over a 2-D lyapunov map of the same plane"))] = None) -> Response:
    job = get_job(request, jobID)
    preview = job.status == "running" and bool(job.levels) and bool(job.level)
    if not preview:
        ready_job(request, jobID)
    over = None
    if overlay is not None:
        other = get_job_or_none(request, overlay)
        if other is None:
            raise Problem(404, f"overlay: no job with id {overlay!r}", type="no-such-job", field="overlay")
        if other.status != "successful":
            raise Problem(422, f"overlay: job {overlay} is {other.status}; only a successful job's result can be drawn",
                          type="invalid-input", field="overlay")
        over = open_dataset(request, overlay)
    ds = open_dataset(request, jobID)
    headers = {"Cache-Control": "max-age=300"}
    if preview:
        # DESIGN CHOICE: a running refined map is drawn on the lattice of its last level done, which
        # every task of that level and the coarser ones has made whole (the points of finer levels
        # already known are left out, so the map is one level's throughout); never cached, it sharpens
        spec = ScanSpec.from_json(job.spec)
        ds = spec.kind_obj.preview(spec, ds, job.level)
        headers = {"Cache-Control": "no-store", "Rayduff-Level": f"{job.level}/{job.levels}"}
    try:
        png = render(ds, overlay=over)
    except InputError as exc:
        raise from_input_error(exc) from None
    except ImportError as exc:  # matplotlib, imported where a plot is drawn, is missing
        raise Problem(501, f"plots are not available on this server: {exc}", type="not-implemented") from None
    return Response(png, media_type="image/png", headers=headers)


def get_job_or_none(request: Request, job_id: str) -> Job | None:
    """The ledger's job ``job_id``, or None (the lookup of an id given as a query parameter)."""
    try:
        return get_job(request, job_id)
    except Problem:
        return None
