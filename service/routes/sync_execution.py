"""Synchronous execution: a small job asked for with ``Prefer: wait=N`` is answered with its results.

OGC API - Processes Part 1 lets a server answer an execute request synchronously at its
discretion when the request carries a ``wait`` preference (RFC 7240 section 4.3) and no
``respond-async`` (/rec/core/process-execute-handle-prefer: such a client is prepared for either
answer), and to create a job for a synchronous execution (/per/core/process-execute-sync-job).
Here the job is created and queued as every job is; then, if the planner estimates it small
(:func:`worker.work_estimate.point_periods` at most ``settings.sync_max_point_periods``), the
request waits up to N seconds (capped at ``settings.sync_max_wait``) for it to end, holding no
thread, and answers:

* successful: ``200`` with the job's results exactly as ``GET /jobs/{id}/results`` gives them
  (/req/core/process-execute-sync-document; ``response: raw``: ``204`` with ``Link`` headers,
  -sync-raw-ref), plus a ``monitor`` link to the job and, for a job served from a stored result,
  a ``via`` link to that job (as its statusInfo has); headers ``Preference-Applied: wait=N`` (the
  N applied, after the cap), ``Location`` (the job) and ``Content-Location`` (its results);
* failed or dismissed meanwhile: the problem ``GET /jobs/{id}/results`` answers, with the same
  headers;
* not ended in time, or not small: None, and the route answers ``201`` with the job's
  statusInfo as without the preference, no ``Preference-Applied`` naming ``wait``.

DESIGN CHOICE: the results are by reference, as every result here: the zarr store and the
NetCDF download are each one request away (a one-point 300-period trajectory's NetCDF is about
0.5 MB). No output is inlined: the sync answer is the async results document with the two links added.

DESIGN CHOICE: no process declares ``sync-execute`` in ``jobControlOptions``. Declaring it would
oblige a synchronous answer to every request *without* ``Prefer``
(/req/core/process-execute-default-execution-mode), changing the answer every existing client
gets, and for jobs of any size; synchronous answers are an opt-in for small jobs only.
"""

from __future__ import annotations

from fastapi import Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from service.problems import Problem
from service.schemas import Link
from worker.planning import plan
from worker.spec import ScanSpec
from worker.status import TERMINAL
from worker.work_estimate import point_periods

from .common import get_job, href, state, wait_for_end
from .results import results_response, successful

__all__ = ["answer_at_once", "is_small"]


def is_small(spec: ScanSpec, max_point_periods: int) -> bool:
    """Whether a job of ``spec`` may be answered synchronously (the module docstring)."""
    work = point_periods(spec, plan(spec))
    return work is not None and work <= max_point_periods


async def answer_at_once(request: Request, job_id: str, asked: int) -> Response | None:
    """The synchronous answer for job ``job_id``, whose request asked to wait ``asked`` seconds;
    None when it is to be answered asynchronously (not small, or not ended in time)."""
    settings = state(request).settings
    job = await run_in_threadpool(get_job, request, job_id)
    if not is_small(ScanSpec.from_json(job.spec), settings.sync_max_point_periods):
        return None
    seconds = min(asked, settings.sync_max_wait)
    job = await wait_for_end(request, job, seconds)
    headers = {"Preference-Applied": f"wait={seconds}", "Location": href(request, f"jobs/{job_id}"),
               "Content-Location": href(request, f"jobs/{job_id}/results")}
    if job.status not in TERMINAL:
        return None
    try:
        successful(job)
    except Problem as problem:
        problem.headers = {**problem.headers, **headers}
        raise
    more = [Link(href=href(request, f"jobs/{job_id}"), rel="monitor", type="application/json", title="the job's status")]
    if job.served_from:
        more.append(Link(href=href(request, f"jobs/{job.served_from}"), rel="via", type="application/json",
                         title="the job whose stored result this job was served from"))
    return results_response(request, job, tuple(more), headers)
