"""``GET /processes``, ``GET /processes/{kind}``, ``POST /processes/{kind}/execution``.

One execution route per kind, each with its own strict body model (so the OpenAPI document
says exactly what every kind accepts), and a catch-all that answers 404 for unknown kinds.
"""

from __future__ import annotations

import secrets
from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse

from rayduff_kernels.model import FIELDS
from service.problems import Problem, from_value_error
from service.schemas import problem_responses, Axis, ProcessList, ProcessSummary, StatusInfo, execute_model, options_model, params_model, request_inputs
from worker.kinds import KINDS
from worker.planning import plan
from worker.spec import LimitExceeded, ScanSpec
from worker.template import estimate_bytes

from .common import href, state, status_info

__all__ = ["router", "describe_process", "create_job"]

router = APIRouter(tags=["processes"], responses=problem_responses(422))

VERSION = "0.1.0"
JOB_CONTROL = ["async-execute", "dismiss"]


def _summary(request: Request, name: str) -> ProcessSummary:
    kind = KINDS[name]
    return ProcessSummary(
        id=name, title=kind.title, description=kind.description, version=VERSION,
        jobControlOptions=JOB_CONTROL, outputTransmission=["reference"],
        links=[{"href": href(request, f"processes/{name}"), "rel": "self", "type": "application/json"},
               {"href": href(request, f"processes/{name}/execution"), "rel": "http://www.opengis.net/def/rel/ogc/1.0/execute",
                "type": "application/json"}],
    )


@router.get("/processes", response_model=ProcessList, response_model_exclude_none=True, summary="the scan kinds")
def list_processes(request: Request) -> ProcessList:
    return ProcessList(processes=[_summary(request, n) for n in KINDS],
                       links=[{"href": href(request, "processes"), "rel": "self", "type": "application/json"}])


def describe_process(request: Request, name: str) -> dict[str, Any]:
    """A kind's OGC process description: every input with its schema, defaults, bounds, units."""
    kind = KINDS[name]
    params_schema = params_model().model_json_schema(by_alias=True)
    options_schema = options_model(name).model_json_schema()
    axis_schema = Axis.model_json_schema()
    axes_schema = {
        "type": "object",
        "propertyNames": {"enum": list(kind.axis_names)},
        "additionalProperties": axis_schema,
        "minProperties": kind.min_axes,
        "maxProperties": kind.max_axes,
    }
    axes_input: dict[str, Any] = {
        "title": "scanned axes",
        "description": "parameter name → {start, stop, num} (both ends included) or {values: [...]}; "
                       f"{kind.min_axes} to {kind.max_axes} axes" + (f", allowed: {', '.join(kind.axis_names)}"
                                                                     if len(kind.axis_names) < len(FIELDS) else ""),
        "schema": axes_schema,
        "minOccurs": 1 if (kind.min_axes and not kind.default_axes) else 0,
        "maxOccurs": 1,
    }
    if kind.default_axes:
        axes_input["default"] = {k: dict(v) for k, v in kind.default_axes.items()}
        axes_schema["default"] = axes_input["default"]
    out = _summary(request, name).model_dump(exclude_none=True)
    out["inputs"] = {
        "params": {"title": "fixed parameters", "description": "model parameters and initial conditions not scanned; "
                   "missing ones take their defaults", "schema": params_schema, "minOccurs": 0, "maxOccurs": 1},
        "axes": axes_input,
        "options": {"title": "numerical options", "description": f"options of a {name} scan, every one with a default",
                    "schema": options_schema, "minOccurs": 0, "maxOccurs": 1},
    }
    out["outputs"] = {
        "zarr": {"title": "zarr v3 store (consolidated metadata) over HTTP", "schema": {"type": "string", "format": "uri",
                 "contentMediaType": "application/vnd+zarr"}},
        "netcdf": {"title": "NetCDF-4 download", "schema": {"type": "string", "format": "uri",
                   "contentMediaType": "application/x-netcdf"}},
        "plot": {"title": "PNG plot", "schema": {"type": "string", "format": "uri", "contentMediaType": "image/png"}},
    }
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


def create_job(request: Request, kind: str, inputs: dict[str, Any]) -> tuple[str, StatusInfo]:
    """Validate, record and queue a job (nothing is computed here)."""
    st = state(request)
    s = st.settings
    try:
        spec = ScanSpec.parse(kind, inputs, max_points=s.max_points)
    except LimitExceeded as exc:
        raise from_value_error(exc, prefix="inputs", status=413, type="too-large") from None
    except ValueError as exc:
        raise from_value_error(exc, prefix="inputs") from None
    size = estimate_bytes(spec)
    if size > s.max_result_bytes:
        raise Problem(413, f"inputs.axes: the result would take {size} bytes, more than this service's limit of "
                           f"{s.max_result_bytes} per job", type="too-large", field="inputs.axes")
    active = st.ledger.count_active()
    if active >= s.max_queued_jobs:
        raise Problem(429, f"{active} jobs are queued or running, the most this service takes; retry later",
                      type="too-many-jobs", headers={"Retry-After": "10"})
    job_id = secrets.token_hex(16)
    job = st.ledger.create(job_id, spec.kind, spec.to_json(), plan(spec).n_tasks)
    st.executor.enqueue(job_id)
    return job_id, status_info(request, job)


def _execution_route(name: str):
    model = execute_model(name)

    def execute(request: Request, response: Response, body: model) -> StatusInfo:  # type: ignore[valid-type]
        job_id, info = create_job(request, name, request_inputs(body))
        response.status_code = 201
        response.headers["Location"] = f"/jobs/{job_id}"
        return info

    execute.__name__ = f"execute_{name}"
    execute.__annotations__ = {"request": Request, "response": Response, "body": model, "return": StatusInfo}
    router.add_api_route(
        f"/processes/{name}/execution", execute, methods=["POST"], status_code=201, response_model=StatusInfo,
        response_model_exclude_none=True,
        summary=f"submit a {name} scan",
        responses={201: {"description": "job accepted; Location: /jobs/{jobID}"}, **problem_responses(400, 413, 422, 429)},
    )


for _name in KINDS:
    _execution_route(_name)


@router.post("/processes/{kind}/execution", include_in_schema=False)
def execute_unknown(kind: str) -> None:
    raise Problem(404, f"no process {kind!r}; known are {', '.join(KINDS)}", type="no-such-process", field="processID")
