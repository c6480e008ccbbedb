"""``GET /processes``, ``GET /processes/{kind}``, ``POST /processes/{kind}/execution``.

One execution route per kind, each with its own strict body model (so the OpenAPI document
says exactly what every kind accepts), and a catch-all that answers 404 for unknown kinds.

Every process is described as executing asynchronously (``jobControlOptions``: async-execute,
dismiss), so a request is answered ``201`` with the job's statusInfo and its absolute
``Location`` whether or not it asked ``Prefer: respond-async`` (OGC
/req/core/process-execute-default-execution-mode, /req/core/process-execute-auto-execution-mode);
when it did, ``Preference-Applied: respond-async`` says it was honoured
(/rec/core/process-execute-preference-applied). A request with ``Prefer: wait=N`` and without
``respond-async`` whose job is small is answered synchronously, with its results, if the job
ends within N seconds (:mod:`.sync_execution`). A request
equal to a successful job's is served from that job's stored result (:mod:`service.result_cache`).
"""

from __future__ import annotations

import secrets
from typing import Annotated, Any, Optional
from urllib.parse import urlencode

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from rayduff_kernels.model import FIELDS
from rayduff_kernels.validation import InputError
from service.access import cache_reader, can_read, current_user
from service.input_references import ReferencePolicy, fetch_reference
from service.inputs import axes_schema, locate, options_schema, params_schema, unwrap
from service.outputs import OUTPUTS, TRANSMISSION
from service.preferences import preferences, wait_seconds
from service.problems import Problem, from_input_error, invalid_input
from service.quotas import check_budget, estimate_periods
from service.result_cache import cache_key, serve_from_cache, wants_fresh
from service.schemas import Link, ProcessList, ProcessSummary, Results, StatusInfo, execute_model, problem_responses
from worker.registry import KINDS
from worker.planning import plan
from worker.spec import LimitExceeded, ScanSpec, input_keys
from worker.template import estimate_bytes

from .common import get_job, href, state, status_info
from .results import open_dataset
from .sync_execution import answer_at_once

__all__ = ["router", "describe_process", "create_job"]

router = APIRouter(tags=["processes"], responses=problem_responses(422))

VERSION = "0.1.0"
JOB_CONTROL = ["async-execute", "dismiss"]


def _summary(request: Request, name: str) -> ProcessSummary:
    kind = KINDS[name]
    return ProcessSummary(
        id=name, title=kind.title, description=kind.description, version=VERSION,
        jobControlOptions=JOB_CONTROL, outputTransmission=[TRANSMISSION],
        links=[{"href": href(request, f"processes/{name}"), "rel": "self", "type": "application/json"},
               {"href": href(request, f"processes/{name}/execution"), "rel": "http://www.opengis.net/def/rel/ogc/1.0/execute",
                "type": "application/json"}],
    )


@router.get("/processes", response_model=ProcessList, response_model_exclude_none=True, summary="the scan kinds, paged")
def list_processes(
    request: Request,
    limit: Annotated[int, Query(ge=1, le=10000, description="processes per page")] = 10,
    offset: Annotated[int, Query(ge=0, le=10**9, description="processes skipped")] = 0,
) -> ProcessList:
    names = list(KINDS)
    page = names[offset:offset + limit]

    def at(off: int) -> str:
        return href(request, "processes") + "?" + urlencode([("limit", limit), ("offset", off)])

    links = [Link(href=at(offset), rel="self", type="application/json")]
    if offset + len(page) < len(names):
        links.append(Link(href=at(offset + limit), rel="next", type="application/json"))
    if offset > 0:
        links.append(Link(href=at(max(0, offset - limit)), rel="prev", type="application/json"))
    return ProcessList(processes=[_summary(request, n) for n in page], links=links)


def describe_process(request: Request, name: str) -> dict[str, Any]:
    """A kind's OGC process description: every input with its schema, defaults, bounds, units."""
    kind = KINDS[name]
    axes_input: dict[str, Any] = {
        "title": "scanned axes",
        "description": "parameter name → {start, stop, num} (both ends included) or {values: [...]}; "
                       f"{kind.min_axes} to {kind.max_axes} axes" + (f", allowed: {', '.join(kind.axis_names)}"
                                                                     if len(kind.axis_names) < len(FIELDS) else ""),
        "schema": axes_schema(kind),
        "minOccurs": 1 if (kind.min_axes and not kind.default_axes) else 0,
        "maxOccurs": 1,
    }
    if kind.default_axes:
        axes_input["default"] = {k: dict(v) for k, v in kind.default_axes.items()}
    out = _summary(request, name).model_dump(exclude_none=True)
    out["inputs"] = {
        "params": {"title": "fixed parameters", "description": "model parameters and initial conditions not scanned; "
                   "missing ones take their defaults", "schema": params_schema(), "minOccurs": 0, "maxOccurs": 1},
        "axes": axes_input,
        "options": {"title": "numerical options", "description": f"options of a {name} scan, every one with a default",
                    "schema": options_schema(kind), "minOccurs": 0, "maxOccurs": 1},
        **{i.name: {"title": i.title, "description": i.description, "schema": dict(i.schema),
                    "minOccurs": 1 if i.required else 0, "maxOccurs": 1} for i in kind.inputs},
    }
    out["outputs"] = {o.id: {"title": o.title, "schema": {"type": "string", "format": "uri", "contentMediaType": o.media_type}}
                      for o in OUTPUTS.values()}
    out["axes"] = {"min": kind.min_axes, "max": kind.max_axes, "allowed": list(kind.axis_names),
                   "default": axes_input.get("default")}
    out["options"] = kind.describe_options()
    out["parameters"] = [{"name": p.name, "default": p.default, "description": p.description, "long_name": p.long_name,
                          "units": p.unit, "symbol": p.symbol, "positive": p.positive} for p in FIELDS]
    return out


@router.get("/processes/{kind}", responses=problem_responses(404), summary="a scan kind's inputs with defaults, bounds, units and descriptions")
def get_process(request: Request, kind: str) -> JSONResponse:
    if kind not in KINDS:
        raise Problem(404, f"no process {kind!r}; known are {', '.join(KINDS)}", type="no-such-process", field="processID")
    return JSONResponse(describe_process(request, kind))


def create_job(request: Request, kind: str, inputs: Any,
               presentation: dict[str, Any] | None = None) -> tuple[str, StatusInfo]:
    """Validate, record and queue a job (nothing is computed here), or serve it from the stored
    result of an identical successful job (then it is successful at once).

    ``inputs``: the request's ``inputs`` member as the client wrote it (each input in-line, as a
    qualified value or by reference); checked by :meth:`ScanSpec.parse`, the one validator."""
    st = state(request)
    s = st.settings

    def fetch(name: str, href: str, media: str | None):
        return fetch_reference(name, href, media, ReferencePolicy.from_settings(s))

    forms: dict = {}  # how each input was given (unwrap's own errors are located already)
    try:
        plain, forms = unwrap(inputs, fetch, input_keys(KINDS[kind]))
        spec = ScanSpec.parse(kind, plain, max_points=s.max_points)
        spec.kind_obj.check_references(spec, lambda loc, ref: _finished_job(request, loc, ref))
    except LimitExceeded as exc:
        raise from_input_error(locate(exc, forms), status=413, type="too-large") from None
    except InputError as exc:
        raise from_input_error(locate(exc, forms)) from None
    size = estimate_bytes(spec)
    if size > s.max_result_bytes:
        raise Problem(413, f"inputs.axes: the result would take {size} bytes, more than this service's limit of "
                           f"{s.max_result_bytes} per job", type="too-large", field="inputs.axes")
    job_id = secrets.token_hex(16)
    key = cache_key(spec)
    # DESIGN CHOICE: looked up before the queue limit: a job served from a stored result takes
    # no worker time, so a full queue does not hold it back
    user = current_user(request)
    if not wants_fresh(spec):
        served = serve_from_cache(st.ledger, lambda j: st.executor.store(j), spec, key, job_id, presentation,
                                  owner=user.name, reader=cache_reader(user, s))
        if served is not None:
            return job_id, status_info(request, served)
    # fair shares (service/quotas.py): the budget of a job and the user's quota, before anything is planned
    cost = estimate_periods(spec)
    check_budget(cost, st.ledger.in_flight().get(user.name, 0), max_job=s.max_job_periods,
                 max_user=s.max_user_periods, user=user.name)
    active = st.ledger.count_active()
    if active >= s.max_queued_jobs:
        raise Problem(429, f"{active} jobs are queued or running, the most this service takes; retry later",
                      type="too-many-jobs", headers={"Retry-After": "10"})
    the_plan = plan(spec)
    job = st.ledger.create(job_id, spec.kind, spec.to_json(), the_plan.n_tasks, cache_key=key,
                           presentation=presentation, levels=len(the_plan.levels) or None, owner=user.name,
                           cost=cost)
    st.executor.enqueue(job_id)
    return job_id, status_info(request, job)


def _finished_job(request: Request, loc: tuple, job_id: Any):
    """The dataset of the successful job ``job_id`` that an input names (at ``loc``), for
    :meth:`worker.kind_support.base.Kind.check_references`; an :class:`InputError` at ``loc`` if there
    is no such job or it has not (yet) succeeded."""
    st = state(request)
    job = st.ledger.get(job_id) if isinstance(job_id, str) else None
    if job is not None and not can_read(current_user(request), job, st.settings):
        job = None  # another user's job, not shared: as if it were not there
    if job is None:
        raise InputError(loc, f"no job with id {job_id!r}", code="not_found")
    if job.status != "successful":
        raise InputError(loc, f"job {job_id} is {job.status}, not successful: only a finished result can be used",
                         code="not_ready")
    return open_dataset(request, job_id)


def _not_supported(field: str, message: str) -> Problem:
    """A value the standard allows but this server does not offer: a 422 naming its field."""
    problem = invalid_input([(field, message)], type="not-supported")
    problem.title = "Not supported by this server"
    return problem


def presentation_of(body) -> dict[str, Any]:
    """How the job's results are to be presented (``response``, ``outputs``), checked: what the
    standard allows but this service does not offer is a 422 problem naming the field."""
    if body.subscriber is not None:
        raise _not_supported("subscriber", "callbacks (OGC conformance class callback) are not offered by this "
                                           "server; follow the job at its Location instead")
    outputs = None
    if body.outputs is not None:
        if not body.outputs:
            raise invalid_input([("outputs", "name at least one output, or leave outputs out for all of them")])
        for oid, req in body.outputs.items():
            if req.transmissionMode not in (None, TRANSMISSION):
                raise _not_supported(f"outputs.{oid}.transmissionMode",
                                     f"this server transmits outputs by {TRANSMISSION} only, not by {req.transmissionMode}")
            fmt = req.format
            if fmt is not None:
                if fmt.mediaType is not None and fmt.mediaType != OUTPUTS[oid].media_type:
                    raise _not_supported(f"outputs.{oid}.format.mediaType",
                                         f"output {oid} is {OUTPUTS[oid].media_type} only, not {fmt.mediaType}")
                for name, value in (("encoding", fmt.encoding), ("schema", fmt.schema_)):
                    if value is not None:
                        raise _not_supported(f"outputs.{oid}.format.{name}", f"output {oid} offers no choice of {name}")
        outputs = sorted(body.outputs)
    return {"response": body.response, "outputs": outputs}


#: RFC 7240 preferences an asynchronous answer honours when asked (``wait``: :mod:`.sync_execution`).
HONOURED_PREFERENCES = ("respond-async",)


def applied_preferences(asked: dict[str, str | None]) -> str | None:
    """The ``Preference-Applied`` value of an asynchronous answer to a request that asked the
    preferences ``asked`` (:func:`service.preferences.preferences`)."""
    applied = [p for p in HONOURED_PREFERENCES if p in asked]
    return ", ".join(applied) or None


def _execution_route(name: str):
    model = execute_model(name)

    async def execute(request: Request, response: Response, body: model, prefer=None):  # type: ignore[valid-type]
        presentation = presentation_of(body)
        job_id, info = await run_in_threadpool(create_job, request, name, body.inputs, presentation)
        asked = preferences(request.headers.getlist("prefer"))
        # DESIGN CHOICE: respond-async beside wait is honoured, and wait is not (RFC 7240 section
        # 4.3 reads the pair as "asynchronously if it takes longer", but every process here is
        # described async-only, and /req/core/process-execute-auto-execution-mode then SHALL
        # answer asynchronously)
        wait = wait_seconds(asked) if "respond-async" not in asked else None
        if wait is not None:
            answered = await answer_at_once(request, job_id, wait)
            if answered is not None:
                return answered
            info = status_info(request, await run_in_threadpool(get_job, request, job_id))
        response.status_code = 201
        response.headers["Location"] = href(request, f"jobs/{job_id}")
        applied = applied_preferences(asked)
        if applied:
            response.headers["Preference-Applied"] = applied
        return info

    execute.__name__ = f"execute_{name}"
    execute.__annotations__ = {
        "request": Request, "response": Response, "body": model,
        "prefer": Annotated[Optional[str], Header(description=(
            "RFC 7240 preferences. respond-async is honoured (and said so in Preference-Applied). wait=N "
            "(delta-seconds), without respond-async: a small job (sync_max_point_periods) is waited for up to N "
            "seconds (at most sync_max_wait) and, if it ended, answered 200 with its results and "
            "Preference-Applied: wait=N; otherwise, and with no or an unreadable wait (ignored, RFC 7240 "
            "section 2), the answer is 201, asynchronous"))],
    }
    router.add_api_route(
        f"/processes/{name}/execution", execute, methods=["POST"], status_code=201, response_model=StatusInfo,
        response_model_exclude_none=True,
        summary=f"submit a {name} scan",
        responses={200: {"description": "Prefer: wait=N, a small job ended in time: its results (as GET "
                                        "/jobs/{id}/results gives them, with a monitor link to the job)",
                         "model": Results,
                         "headers": {"Location": {"description": "the job's URL", "schema": {"type": "string"}},
                                     "Content-Location": {"description": "the job's results", "schema": {"type": "string"}},
                                     "Preference-Applied": {"description": "wait=N, the seconds applied",
                                                            "schema": {"type": "string"}}}},
                   204: {"description": "as 200, for response: raw: one Link header per output and the job's "
                                        "monitor link, no body",
                         "headers": {"Link": {"description": "RFC 8288 links to the outputs", "schema": {"type": "string"}},
                                     "Preference-Applied": {"description": "wait=N, the seconds applied",
                                                            "schema": {"type": "string"}}}},
                   201: {"description": "job accepted (or served from the stored result of an identical job: then "
                                        "already successful); Location: its absolute URL",
                         "headers": {"Location": {"description": "the job's URL", "schema": {"type": "string"}},
                                     "Preference-Applied": {"description": "respond-async, when it was asked",
                                                            "schema": {"type": "string"}}}},
                   **problem_responses(400, 413, 422, 429)},
    )


for _name in KINDS:
    _execution_route(_name)


@router.post("/processes/{kind}/execution", include_in_schema=False)
def execute_unknown(kind: str) -> None:
    raise Problem(404, f"no process {kind!r}; known are {', '.join(KINDS)}", type="no-such-process", field="processID")
