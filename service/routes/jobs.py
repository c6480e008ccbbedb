"""``GET /jobs`` (filtered, paged), ``GET /jobs/{jobID}``, ``DELETE /jobs/{jobID}``.

The job list is OGC API - Processes 1.0's (class job-list): filters ``type``, ``processID``
(or ``kind``), ``status``, ``datetime`` (on ``created``) and ``minDuration``/``maxDuration``
(:mod:`service.job_filters`, applied in one ledger query), ``limit``/``offset`` pages whose
``self``/``next``/``prev`` links keep every filter. It lists the caller's own jobs unless
``owner`` says otherwise (``all``: every job the caller may read; a user name: theirs), and
``DELETE`` is the owner's or an admin's (:mod:`service.access`).
"""

from __future__ import annotations

import logging
from typing import Annotated, Literal, Optional

from fastapi import APIRouter, Query, Request
from starlette.concurrency import run_in_threadpool
from urllib.parse import urlencode

from service.access import OWNER_ALL, OWNER_ME, current_user, list_scope
from service.job_filters import created_bounds, duration_bound
from service.users import NAME_RULE
from worker.status import STATUSES, TERMINAL
from service.problems import Problem, field_error
from service.schemas import problem_responses, JOB_STATUS, JobList, Link, StatusInfo
from worker.registry import KINDS

from .common import get_job, href, state, status_info, wait_for_end

__all__ = ["router"]

log = logging.getLogger("rayduff.service")
router = APIRouter(tags=["jobs"], responses=problem_responses(422))
KIND = Literal[tuple(KINDS)]  # type: ignore[valid-type]
#: The type of every job here (statusInfo ``type``): created by this OGC API - Processes.
JOB_TYPE = "process"


@router.get("/jobs", response_model=JobList, responses=problem_responses(422), response_model_exclude_none=True,
            summary="jobs, newest first, filtered (OGC job list: type, processID, status, datetime, minDuration, maxDuration), paged")
def list_jobs(
    request: Request,
    status: Annotated[Optional[list[JOB_STATUS]], Query(description="only jobs in these states")] = None,
    kind: Annotated[Optional[list[KIND]], Query(description="only jobs of these kinds")] = None,
    processID: Annotated[Optional[list[KIND]], Query(description="the same as kind (OGC name)")] = None,
    type: Annotated[Optional[list[str]], Query(description=(
        "only jobs of these types; every job here is of type 'process' (created by this OGC API - Processes)"))] = None,
    datetime: Annotated[Optional[str], Query(description=(
        "only jobs created at this RFC 3339 date-time or within this interval: start/end, either end open as "
        "'..' or empty (2024-05-01T00:00:00Z/.., ../2024-05-02T12:00:00+02:00)"))] = None,
    minDuration: Annotated[Optional[list[int]], Query(description=(
        "only jobs that ran at least this many seconds (finished - started; now - started while running); "
        "jobs never started are left out"))] = None,
    maxDuration: Annotated[Optional[list[int]], Query(description=(
        "only jobs that ran at most this many seconds (as minDuration)"))] = None,
    limit: Annotated[int, Query(ge=1, le=1000, description="jobs per page")] = 100,
    offset: Annotated[int, Query(ge=0, le=10**9, description="jobs skipped")] = 0,
    owner: Annotated[str, Query(description=(
        "whose jobs: 'me' (the caller's own, the default), 'all' (every job the caller may read: their own, "
        "shared ones, and every job for an admin), or a user name (that user's jobs the caller may read)"))] = OWNER_ME,
) -> JobList:
    kinds = sorted(set((kind or []) + (processID or [])))
    for k in kinds:
        if k not in KINDS:
            raise Problem(422, f"kind: unknown kind {k!r}; known are {', '.join(KINDS)}", type="invalid-input",
                          field="kind", errors=[field_error("kind", f"unknown kind {k!r}", "unknown_name")])
    if owner not in (OWNER_ME, OWNER_ALL) and not NAME_RULE.fullmatch(owner):
        raise Problem(422, f"owner: {owner!r} is neither 'me', 'all' nor a user name", type="invalid-input",
                      field="owner", errors=[field_error("owner", "not 'me', 'all' nor a user name")])
    scope = list_scope(current_user(request), state(request).settings, owner)
    created_from, created_to = created_bounds(datetime)
    min_s, max_s = duration_bound(minDuration, "minDuration"), duration_bound(maxDuration, "maxDuration")
    if type is not None and JOB_TYPE not in type:
        jobs, total = [], 0  # (/req/job-list/type-response) no job here is of another type
    else:
        jobs, total = state(request).ledger.list(statuses=status, kinds=kinds, limit=limit, offset=offset,
                                                 created_from=created_from, created_to=created_to,
                                                 min_duration=min_s, max_duration=max_s, **scope)
    infos = [status_info(request, j) for j in jobs]
    kept = [(k, v) for k, v in request.query_params.multi_items() if k not in ("limit", "offset")]

    def page(off: int) -> str:  # every filter of this request, so that the pages are of one selection
        return href(request, "jobs") + "?" + urlencode(kept + [("limit", limit), ("offset", off)])

    links = [Link(href=page(offset), rel="self", type="application/json")]
    if offset + len(jobs) < total:
        links.append(Link(href=page(offset + limit), rel="next", type="application/json"))
    if offset > 0:
        links.append(Link(href=page(max(0, offset - limit)), rel="prev", type="application/json"))
    return JobList(jobs=infos, numberMatched=total, numberReturned=len(infos), links=links)


#: The longest a status request may wait for its job to end (seconds).
MAX_WAIT = 60.0


@router.get("/jobs/{jobID}", response_model=StatusInfo, responses=problem_responses(404), response_model_exclude_none=True, summary="a job's statusInfo; with wait, once the job has ended or wait seconds have passed")
async def get_status(
    request: Request, jobID: str,
    wait: Annotated[float, Query(ge=0, le=MAX_WAIT, description=(
        "seconds to hold the answer until the job has ended (successful, failed or dismissed); "
        "0 answers at once. The answer is the job's status when it ended or the time was up"))] = 0.0,
) -> StatusInfo:
    # DESIGN CHOICE: every client polls this, so it is one indexed SQLite read (the job's row and
    # its chunk count, one statement) and nothing else: no store read, nothing asked of the dask
    # client (progress is what the ledger recorded, not what the scheduler thinks). The sync
    # read runs in the threadpool, so it never holds up the event loop; the reader never waits
    # for the executor's writes (WAL, a connection per thread). A waiting request sleeps in the
    # event loop between reads (service/job_events.py), holding no thread.
    job = await wait_for_end(request, await run_in_threadpool(get_job, request, jobID), wait)
    return status_info(request, job)


@router.delete("/jobs/{jobID}", response_model=StatusInfo, responses=problem_responses(403, 404), response_model_exclude_none=True, summary="dismiss a job: cancel its tasks, remove its store")
def dismiss(request: Request, jobID: str) -> StatusInfo:
    st = state(request)
    job = get_job(request, jobID, manage=True)
    if job.status != "dismissed":
        job = st.ledger.transition(jobID, "dismissed", "dismissed by request")
    store = st.executor.store(jobID)
    try:
        store.mark_dismissed()  # the marker first: running tasks stop at their next block
    except Exception:  # noqa: BLE001  (the job is dismissed; its tasks are still cancelled)
        log.exception("job %s: writing the dismissed marker failed", jobID)
    # then, once its running tasks have ended (Executor.dismiss says why), the store with
    # whatever they wrote meanwhile: once this answers, nothing of the job is written. Its
    # results are refused from the ledger's "dismissed" on, so the store waits for this
    st.executor.dismiss(jobID)
    try:
        store.remove_result()
    except Exception:  # noqa: BLE001  (the job is dismissed; leftover files are only space)
        log.exception("job %s: removing the store failed", jobID)
    return status_info(request, job)


assert set(STATUSES) >= TERMINAL
