"""What the route modules share: the app's state, job lookup, statusInfo, links."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from fastapi import Request
from starlette.concurrency import run_in_threadpool

from service.access import can_manage, can_read, current_user
from service.config import Settings
from service.executor import Executor
from service.job_events import JobEvents
from service.ledger import Job, Ledger
from service.problems import Problem
from service.schemas import Link, StatusInfo
from service.sessions import Sessions
from service.users import Directory
from worker.status import TERMINAL

__all__ = ["State", "state", "get_job", "status_info", "href", "wait_for_end"]


@dataclass
class State:
    settings: Settings
    ledger: Ledger
    executor: Executor
    events: JobEvents = field(default_factory=JobEvents)
    #: who a token is (:mod:`service.users`), and the web page's sessions (:mod:`service.sessions`)
    directory: Directory | None = None
    sessions: Sessions = field(default_factory=lambda: Sessions(3600))


def state(request: Request) -> State:
    return request.app.state.rayduff


def href(request: Request, path: str) -> str:
    """An absolute URL of ``path`` on this server."""
    return str(request.base_url).rstrip("/") + "/" + path.lstrip("/")


def get_job(request: Request, job_id: str, *, manage: bool = False) -> Job:
    """The job ``job_id`` if the request's user may read it (``manage``: share or dismiss it too,
    else 403); a job they may not read is 404, as one that is not there (:mod:`service.access`)."""
    st = state(request)
    job = st.ledger.get(job_id) if _plausible(job_id) else None
    user = current_user(request)
    if job is None or not can_read(user, job, st.settings):
        raise Problem(404, f"no job with id {job_id!r}", type="no-such-job", field="jobID")
    if manage and not can_manage(user, job):
        raise Problem(403, f"job {job_id} is {job.owner}'s: only its owner or an admin may change it",
                      type="forbidden", field="jobID")
    return job


async def wait_for_end(request: Request, job: Job, seconds: float) -> Job:
    """``job`` as the ledger has it once it has ended (successful, failed or dismissed) or
    ``seconds`` have passed, whichever is first (at once for ``seconds`` <= 0 or a job ended).

    Sleeps in the event loop between reads (:mod:`service.job_events`), holding no thread; each
    ledger read runs in the threadpool."""
    if seconds <= 0 or job.status in TERMINAL:
        return job
    events = state(request).events
    deadline = time.monotonic() + seconds
    while job.status not in TERMINAL:
        left = deadline - time.monotonic()
        if left <= 0:
            break
        # re-read at least every 5 s: a change made by another process is not notified here
        await events.wait(job.id, min(left, 5.0))
        job = await run_in_threadpool(get_job, request, job.id)
        if events.closed:
            break
    return job


def _plausible(job_id: str) -> bool:
    return len(job_id) == 32 and all(c in "0123456789abcdef" for c in job_id)


def status_info(request: Request, job: Job) -> StatusInfo:
    links = [
        Link(href=href(request, f"jobs/{job.id}"), rel="self", type="application/json", title="status"),
        Link(href=href(request, f"processes/{job.kind}"), rel="process", type="application/json", title=job.kind),
    ]
    if job.status == "running" and job.levels and job.level:
        links.append(Link(href=href(request, f"jobs/{job.id}/plot.png"), rel="preview", type="image/png",
                          title=f"plot of level {job.level} of {job.levels} (still running)"))
    if job.status == "successful":
        links += [
            Link(href=href(request, f"jobs/{job.id}/results"), rel="http://www.opengis.net/def/rel/ogc/1.0/results",
                 type="application/json", title="results"),
            Link(href=href(request, f"jobs/{job.id}/zarr"), rel="alternate", type="application/vnd+zarr",
                 title="zarr store"),
            Link(href=href(request, f"jobs/{job.id}/result.nc"), rel="alternate", type="application/x-netcdf",
                 title="NetCDF download"),
            Link(href=href(request, f"jobs/{job.id}/plot.png"), rel="preview", type="image/png", title="plot"),
        ]
    if job.served_from:
        links.append(Link(href=href(request, f"jobs/{job.served_from}"), rel="via", type="application/json",
                          title="the job whose stored result this job was served from"))
    return StatusInfo(
        jobID=job.id, processID=job.kind, status=job.status, message=job.message, progress=job.progress,
        created=job.created, started=job.started, finished=job.finished, updated=job.updated,
        chunks=job.n_chunks, chunksDone=min(job.chunks_done, job.n_chunks), servedFrom=job.served_from,
        level=job.levels if job.levels and job.status == "successful" else job.level, levels=job.levels, links=links,
        owner=job.owner, shared=job.shared,
    )
