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
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, create_model, model_validator

from rayduff_kernels.model import FIELDS, python_name
from service.outputs import OUTPUTS
from worker.kinds import KINDS, Kind

__all__ = [
    "STRICT",
    "Axis",
    "params_model",
    "options_model",
    "inputs_model",
    "execute_model",
    "request_inputs",
    "INPUT_FORMS",
    "InputReference",
    "QualifiedValue",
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


#: The forms an input value takes in an execute request (OGC API - Processes 1.0, 7.11.2):
#: the object itself, a qualified value ``{"value": object, "mediaType": "application/json"}``
#: (/req/core/process-execute-input-inline-object) or a reference ``{"href": URL}``
#: (/req/core/process-execute-inputs, resolved by the route). Error locations name the form
#: after the input (``inputs.params.qualified.value.F``); problems leave it out of ``field``.
INPUT_FORMS = ("inline", "qualified", "reference")


def _input_form(value: Any) -> str:
    if isinstance(value, dict):
        if "href" in value:
            return "reference"
        if "value" in value:
            return "qualified"
    return "inline"


class InputReference(BaseModel):
    """An input given by reference: a link to its JSON value (OGC link.yaml)."""

    model_config = ConfigDict(extra="forbid", strict=True)
    href: str = Field(..., description="http(s) URL of the input's JSON value")
    rel: Optional[str] = None
    type: Optional[str] = Field(None, description="media type of the value; application/json if given")
    hreflang: Optional[str] = None
    title: Optional[str] = None


class QualifiedValue(BaseModel):
    """Base of the qualified input values (OGC qualifiedInputValue.yaml): ``value`` and its media type."""

    model_config = STRICT


def _input_type(name: str, plain: Any, optional: bool = False):
    """``plain`` or its qualified value or a reference, chosen by the value's shape."""
    qualified = create_model(
        f"Qualified{name}", __base__=QualifiedValue, __doc__=f"{name} as an OGC qualified value",
        value=(plain, Field(..., description="the value")),
        mediaType=(Optional[Literal["application/json"]], Field(None, description="application/json if given")),
    )
    union = Annotated[Union[Annotated[plain, Tag("inline")], Annotated[qualified, Tag("qualified")],
                            Annotated[InputReference, Tag("reference")]], Discriminator(_input_form)]
    return Optional[union] if optional else union


@lru_cache(maxsize=None)
def inputs_model(kind_name: str) -> type[BaseModel]:
    kind = KINDS[kind_name]
    prefix = kind_name.capitalize()
    axes_t = _axes_type(kind)
    axes_default = None if (kind.default_axes or kind.min_axes == 0) else ...
    return create_model(
        f"{prefix}Inputs",
        __config__=STRICT,
        params=(_input_type("Parameters", params_model()),
                Field(default_factory=lambda: params_model()(), description="fixed parameters")),
        axes=(_input_type(f"{prefix}Axes", axes_t, optional=axes_default is None),
              Field(axes_default, description="scanned axes")),
        options=(_input_type(f"{prefix}Options", options_model(kind_name)),
                 Field(default_factory=lambda: options_model(kind_name)(), description="options")),
    )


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
    """The body of ``POST /processes/{kind}/execution`` (OGC execute request, execute.yaml)."""
    return create_model(
        f"{kind_name.capitalize()}Execute",
        __config__=STRICT,
        inputs=(inputs_model(kind_name), Field(..., description="params, axes and options")),
        outputs=(Optional[dict[_OUTPUT_ID, OutputRequest]], Field(  # type: ignore[valid-type]
            None, description="the outputs the results present (default: all); every one by reference")),
        response=(Optional[Literal["raw", "document"]], Field(None, description=(
            "how GET /jobs/{jobID}/results presents them: 'document' (a JSON object of links, the "
            "default here) or 'raw' (204 with one Link header per output)"))),
        subscriber=(Optional[dict[str, Any]], Field(None, description="callbacks are not offered: refused")),
    )


def request_inputs(body: BaseModel, resolved: dict[str, Any] | None = None) -> dict[str, Any]:
    """The inputs a client gave, as plain JSON with only what it set (public names).

    ``resolved``: input name → the plain model of an input given by reference (resolved by
    the route); a qualified value is its ``value``."""
    inputs = body.inputs  # type: ignore[attr-defined]

    def plain(name: str):
        value = (resolved or {}).get(name, getattr(inputs, name))
        if isinstance(value, InputReference):
            raise ValueError(f"inputs.{name}: a reference not resolved")
        return value.value if isinstance(value, QualifiedValue) else value

    params, options, axes = plain("params"), plain("options"), plain("axes")
    out: dict[str, Any] = {
        "params": params.model_dump(by_alias=True, exclude_unset=True),
        "options": options.model_dump(exclude_unset=True),
    }
    if axes is not None:
        out["axes"] = {name: axis.as_json() for name, axis in axes.items()}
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
    chunksDone: int = Field(..., ge=0, description="chunks recorded done (none for a job served from a stored result)")
    servedFrom: Optional[str] = Field(None, description=(
        "the job whose stored result this job was served from (an identical request, same code): nothing was computed"))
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
    500: "the job failed in its computation or storage (GET /jobs/{jobID}/results of a failed job)",
    406: "the Accept header accepts none of this resource's media types",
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
