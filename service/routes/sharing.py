"""``GET``/``PUT /jobs/{jobID}/sharing``: whether a job is shared with every user of the service.

DESIGN CHOICE: a sub-resource of the job, not ``PATCH /jobs/{jobID}``: OGC API - Processes Part 4
(job management) gives ``PATCH`` on a job the meaning "change its execute request", and a
sub-resource extends the job without taking over a path or method the standard defines. ``PUT``
replaces the whole (small) document, so a repeated request does no more than the first. Reading
it is for whoever reads the job; changing it for its owner or an admin (:mod:`service.access`).
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from pydantic import BaseModel, ConfigDict, Field

from service.schemas import problem_responses

from .common import get_job, state

__all__ = ["router", "Sharing"]

router = APIRouter(tags=["jobs"], responses=problem_responses(404, 422))


class SharingRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    shared: bool = Field(..., description="true: every user of the service may read the job; false: its owner and admins only")


class Sharing(SharingRequest):
    jobID: str
    owner: str | None = Field(None, description="the job's owner (none: a job from before owners, every admin's)")


def _sharing(job) -> Sharing:
    return Sharing(jobID=job.id, owner=job.owner, shared=job.shared)


@router.get("/jobs/{jobID}/sharing", response_model=Sharing, summary="whether the job is shared with every user")
def get_sharing(request: Request, jobID: str) -> Sharing:
    return _sharing(get_job(request, jobID))


@router.put("/jobs/{jobID}/sharing", response_model=Sharing, responses=problem_responses(400, 403, 404, 422),
            summary="share the job with every user of the service, or stop sharing it (its owner or an admin)")
def put_sharing(request: Request, jobID: str, body: SharingRequest) -> Sharing:
    get_job(request, jobID, manage=True)
    return _sharing(state(request).ledger.set_shared(jobID, body.shared))
