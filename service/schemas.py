"""Pydantic request and response models, derived from the model and the kinds.

Nothing is retyped here: parameter names, defaults, descriptions, units and the positive
constraint come from :data:`rayduff_kernels.model.FIELDS`; option types, defaults, bounds
and descriptions from each kind's options (themselves ``ScanOptions.describe()`` plus the
kind's own). Request models are strict: unknown fields are refused (``extra="forbid"``),
numbers must be finite, integers must be integers, and strings are not numbers.

The deeper checks that need more than one field (axis rules of a kind, limits) are
:meth:`worker.spec.ScanSpec.parse`'s; the route runs both.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

from rayduff_kernels.model import FIELDS, python_name
from worker.kinds import KINDS, Kind

__all__ = [
    "STRICT",
    "Axis",
    "params_model",
    "options_model",
    "inputs_model",
    "execute_model",
    "request_inputs",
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

JOB_STATUS = Literal["accepted", "running", "successful", "failed", "dismissed"]


def _axis_schema(schema: dict[str, Any]) -> None:
    """The axis JSON schema says what the validator enforces: one of the two forms, no nulls."""
    for prop in schema.get("properties", {}).values():
        if "anyOf" in prop:
            kept = [s for s in prop.pop("anyOf") if s.get("type") != "null"]
            prop.update(kept[0])
        prop.pop("default", None)
    ranged = ("start", "stop", "num")
    schema["oneOf"] = [
        {"required": ["values"], "not": {"anyOf": [{"required": [k]} for k in ranged]}},
        {"required": list(ranged), "not": {"required": ["values"]}},
    ]


class Axis(BaseModel):
    """One scanned axis: ``{start, stop, num}`` (both ends included) or ``{values: [...]}``."""

    model_config = ConfigDict(**STRICT, json_schema_extra=_axis_schema)
    start: Optional[float] = Field(None, description="first value")
    stop: Optional[float] = Field(None, description="last value (included)")
    num: Optional[int] = Field(None, ge=1, description="number of values, >= 1")
    values: Optional[list[float]] = Field(None, min_length=1, description="the values, instead of start/stop/num")

    @model_validator(mode="after")
    def _one_form(self):
        ranged = [self.start is not None, self.stop is not None, self.num is not None]
        if self.values is not None:
            if any(ranged):
                raise ValueError("give either values or start, stop and num, not both")
        elif not all(ranged):
            missing = [n for n, given in zip(("start", "stop", "num"), ranged) if not given]
            raise ValueError(f"an axis needs start, stop and num (missing {', '.join(missing)}) or values")
        return self

    def as_json(self) -> dict[str, Any]:
        return self.model_dump(exclude_none=True)


@lru_cache(maxsize=None)
def params_model() -> type[BaseModel]:
    """Every model parameter and initial condition, optional, by public name."""
    fields: dict[str, Any] = {}
    for p in FIELDS:
        extra = {"x-unit": p.unit, "x-symbol": p.symbol}
        fields[python_name(p.name)] = (
            float,
            Field(p.default, alias=p.name, description=p.description, gt=0 if p.positive else None,
                  json_schema_extra=extra),
        )
    return create_model("Parameters", __config__=STRICT, __doc__="Fixed parameter values (the rest take their defaults).",
                        **fields)


_TYPES = {"integer": int, "number": float, "boolean": bool, "string": str}


def _drop_default(schema: dict[str, Any]) -> None:
    schema.pop("default", None)


@lru_cache(maxsize=None)
def options_model(kind_name: str) -> type[BaseModel]:
    kind = KINDS[kind_name]
    fields: dict[str, Any] = {}
    for name, opt in kind.options().items():
        tp: Any = Literal[tuple(opt.choices)] if opt.choices else _TYPES[opt.type]  # type: ignore[misc]
        kw: dict[str, Any] = {"description": opt.description}
        if opt.minimum is not None:
            kw["gt" if opt.exclusive_minimum else "ge"] = opt.minimum
        if opt.maximum is not None:
            kw["le"] = opt.maximum
        if opt.default is None:  # a default that depends on the request: documented in prose, not as null
            kw["json_schema_extra"] = _drop_default
        fields[name] = (tp, Field(opt.default, **kw))
    return create_model(f"{kind_name.capitalize()}Options", __config__=STRICT,
                        __doc__=f"Options of a {kind_name} scan; every one has a default.", **fields)


def _axes_type(kind: Kind):
    names = Literal[tuple(kind.axis_names)]  # type: ignore[misc]
    return Annotated[
        dict[names, Axis],  # type: ignore[valid-type]
        Field(min_length=kind.min_axes, max_length=kind.max_axes,
              description=(f"{kind.min_axes} to {kind.max_axes}" if kind.min_axes != kind.max_axes else str(kind.min_axes))
              + " axes, by parameter name"
              + (f"; default {sorted(kind.default_axes)}" if kind.default_axes else "")),
    ]


@lru_cache(maxsize=None)
def inputs_model(kind_name: str) -> type[BaseModel]:
    kind = KINDS[kind_name]
    axes_t = _axes_type(kind)
    axes_default = None if (kind.default_axes or kind.min_axes == 0) else ...
    return create_model(
        f"{kind_name.capitalize()}Inputs",
        __config__=STRICT,
        params=(params_model(), Field(default_factory=lambda: params_model()(), description="fixed parameters")),
        axes=(Optional[axes_t] if axes_default is None else axes_t, Field(axes_default, description="scanned axes")),
        options=(options_model(kind_name), Field(default_factory=lambda: options_model(kind_name)(), description="options")),
    )


@lru_cache(maxsize=None)
def execute_model(kind_name: str) -> type[BaseModel]:
    """The body of ``POST /processes/{kind}/execution`` (OGC execute request)."""
    return create_model(
        f"{kind_name.capitalize()}Execute",
        __config__=STRICT,
        inputs=(inputs_model(kind_name), Field(..., description="params, axes and options")),
        response=(Optional[Literal["document"]], Field(None, description="only 'document' is offered")),
    )


def request_inputs(body: BaseModel) -> dict[str, Any]:
    """The inputs a client gave, as plain JSON with only what it set (public names)."""
    inputs = body.inputs  # type: ignore[attr-defined]
    out: dict[str, Any] = {
        "params": inputs.params.model_dump(by_alias=True, exclude_unset=True),
        "options": inputs.options.model_dump(exclude_unset=True),
    }
    if inputs.axes is not None:
        out["axes"] = {name: axis.as_json() for name, axis in inputs.axes.items()}
    return out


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
    chunksDone: int = Field(..., ge=0, description="chunks recorded done")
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
    """Where a successful job's result is: links and the same as named outputs."""

    zarr: Link
    netcdf: Link
    plot: Link
    links: list[Link] = []


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    version: str
    ledger: Literal["ok", "error"]
    scheduler: Optional[str] = None
    workers: int
    worker_addresses: list[str] = []
    jobs_active: int
    detail: Optional[str] = None


class FieldError(BaseModel):
    field: Optional[str] = None
    message: str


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
    404: "unknown process, job or key; or results not ready (OGC result-not-ready)",
    413: "over a limit: request size, points per job or result size",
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
