"""Pydantic models of the API's envelopes and answers: the execute request's envelope, statusInfo, lists, problems.

The execute request's ``inputs`` are not a pydantic model: the one validator of every layer
checks them (:meth:`worker.spec.ScanSpec.parse`), and their JSON schema is derived from the same
specifications (:mod:`service.inputs`). Envelope models are strict: unknown fields are refused
(``extra="forbid"``).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, create_model

from rayduff_kernels.validation import ErrorCode
from service.inputs import inputs_schema
from service.outputs import OUTPUTS
from worker.registry import KINDS
from worker.status import JobStatus

__all__ = [
    "STRICT",
    "execute_model",
    "OutputRequest",
    "LandingPage",
    "Link",
    "StatusInfo",
    "JobList",
    "ProcessSummary",
    "ProcessList",
    "Results",
    "Health",
    "JOB_STATUS",
    "ProblemDetail",
    "problem_responses",
]

STRICT = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, populate_by_name=False)

#: The job statuses (one type, :data:`worker.status.JobStatus`).
JOB_STATUS = JobStatus


class OutputFormat(BaseModel):
    model_config = STRICT
    mediaType: Optional[str] = Field(None, description="the output's media type (as its description says)")
    encoding: Optional[str] = Field(None, description="not offered: refused")
    schema_: Optional[Any] = Field(None, alias="schema", description="not offered: refused")


class OutputRequest(BaseModel):
    """One requested output (OGC output.yaml)."""

    model_config = STRICT
    format: Optional[OutputFormat] = None
    transmissionMode: Optional[Literal["value", "reference"]] = Field(
        None, description="only 'reference' is offered (the default here)")


_OUTPUT_ID = Literal[tuple(OUTPUTS)]  # type: ignore[valid-type]


@lru_cache(maxsize=None)
def execute_model(kind_name: str) -> type[BaseModel]:
    """The body of ``POST /processes/{kind}/execution`` (OGC execute request, execute.yaml).

    DESIGN CHOICE: the model checks the request's envelope only (``outputs``, ``response``,
    ``subscriber``; ``inputs`` an object); what ``inputs`` holds is checked by the one
    validator of every layer (:meth:`worker.spec.ScanSpec.parse`, after
    :func:`service.inputs.unwrap`), and its schema here is derived from the same specifications
    (:func:`service.inputs.inputs_schema`), so the document says what the checks enforce."""
    schema = inputs_schema(KINDS[kind_name])
    return create_model(
        f"{kind_name.capitalize()}Execute",
        __config__=STRICT,
        inputs=(dict[str, Any], Field(..., description="params, axes and options",
                                      json_schema_extra=lambda s: (s.clear(), s.update(schema)))),
        outputs=(Optional[dict[_OUTPUT_ID, OutputRequest]], Field(  # type: ignore[valid-type]
            None, description="the outputs the results present (default: all); every one by reference")),
        response=(Optional[Literal["raw", "document"]], Field(None, description=(
            "how GET /jobs/{jobID}/results presents them: 'document' (a JSON object of links, the "
            "default here) or 'raw' (204 with one Link header per output)"))),
        subscriber=(Optional[dict[str, Any]], Field(None, description="callbacks are not offered: refused")),
    )


# ---------------------------------------------------------------------- responses
class Link(BaseModel):
    href: str
    rel: str
    type: Optional[str] = None
    title: Optional[str] = None


class StatusInfo(BaseModel):
    """OGC API – Processes statusInfo."""

    jobID: str
    processID: str
    type: Literal["process"] = "process"
    status: JOB_STATUS
    message: Optional[str] = None
    progress: int = Field(..., ge=0, le=100)
    created: str
    started: Optional[str] = None
    finished: Optional[str] = None
    updated: str
    chunks: int = Field(..., ge=0, description="chunks (tasks) planned")
    chunksDone: int = Field(..., ge=0, description="chunks recorded done (none for a job served from a stored result)")
    servedFrom: Optional[str] = Field(None, description=(
        "the job whose stored result this job was served from (an identical request, same code): nothing was computed"))
    level: Optional[int] = Field(None, ge=0, description=(
        "a job whose result comes in levels (a refined map, option refine): how many are done; once level k is, "
        "its store reads as a complete map on level k's lattice and its plot shows it (0: none yet)"))
    levels: Optional[int] = Field(None, ge=1, description="a job whose result comes in levels: how many it has")
    owner: Optional[str] = Field(None, description="the user who submitted it (none: a job from before owners)")
    shared: Optional[bool] = Field(None, description=(
        "whether its owner shared it with every user of the service (PUT /jobs/{jobID}/sharing)"))
    links: list[Link] = []


class JobList(BaseModel):
    jobs: list[StatusInfo]
    numberMatched: int
    numberReturned: int
    links: list[Link] = []


class ProcessSummary(BaseModel):
    id: str
    title: str
    description: str
    version: str
    jobControlOptions: list[str]
    outputTransmission: list[str]
    links: list[Link] = []


class ProcessList(BaseModel):
    processes: list[ProcessSummary]
    links: list[Link] = []


class Results(BaseModel):
    """Where a successful job's result is (OGC results.yaml, ``response: document``): each
    requested output by reference, and the same in ``links``."""

    zarr: Optional[Link] = None
    netcdf: Optional[Link] = None
    plot: Optional[Link] = None
    links: list[Link] = []


class LandingPage(BaseModel):
    """OGC API landing page (landingPage.yaml): links to the API definition, conformance,
    processes and jobs."""

    title: str
    description: str
    links: list[Link]


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    version: str
    ledger: Literal["ok", "error"]
    scheduler: Optional[str] = None
    workers: int
    worker_addresses: list[str] = []
    jobs_active: int
    kernels: Literal["ready", "warming", "failed", "unknown"] = Field(
        "unknown", description="the workers' compiled kernels: warming while a worker compiles (or loads) them; "
        "a job submitted meanwhile is accepted and runs once its kernels are there; unknown when no worker has "
        "answered for a minute")
    warmup: dict[str, dict] = Field(
        default_factory=dict, description="per worker address: state, the stage under way (stage, done of total), "
        "each finished stage's seconds and whether it was compiled or loaded from numba's cache")
    detail: Optional[str] = None
    sign_in: bool = Field(False, description="whether this server asks for credentials (a users file or a token): "
                          "a browser signs in at /sign-in. The web page reads it here, where asking a protected "
                          "route would cost a 401, an error in the browser's console, on every page load")


class FieldError(BaseModel):
    field: Optional[str] = None
    message: str
    code: ErrorCode = Field(description="what is wrong, for programs to branch on (the message is for people)")


class ProblemDetail(BaseModel):
    """RFC 7807 problem details (``application/problem+json``), as every error is answered."""

    model_config = ConfigDict(extra="allow")
    type: str
    title: str
    status: int
    detail: str
    instance: Optional[str] = None
    field: Optional[str] = Field(None, description="dotted path of the first offending field")
    errors: Optional[list[FieldError]] = None


_PROBLEM_TEXT = {
    400: "malformed request (e.g. malformed JSON)",
    403: "the job is another user's: only its owner or an admin may change it",
    404: "unknown process, job or key (or a job of another user, not shared); or results not ready (OGC result-not-ready)",
    500: "the job failed in its computation or storage (GET /jobs/{jobID}/results of a failed job)",
    406: "the Accept header accepts none of this resource's media types",
    413: "over a limit: request size, points per job or result size",
    416: "the Range header asks for bytes outside the object (Content-Range: bytes */SIZE)",
    422: "invalid input; `field` names it",
    429: "too many jobs queued or running; retry later",
    501: "not available on this server",
}


def problem_responses(*codes: int) -> dict[int, dict[str, Any]]:
    """OpenAPI ``responses`` entries for these problem status codes (``application/problem+json``)."""
    return {
        code: {"model": ProblemDetail, "description": _PROBLEM_TEXT.get(code, "problem"),
               "content": {"application/problem+json": {"schema": {"$ref": "#/components/schemas/ProblemDetail"}}}}
        for code in codes
    }
