"""The inputs of an execute request: their three forms unwrapped for the one validator, and their JSON schema.

OGC API - Processes 1.0 (7.11.2) lets each input (``params``, ``axes``, ``options``, and a kind's
own, :class:`worker.kind_support.base.KindInput`) be given
as the object itself, as a qualified value ``{"value": object, "mediaType": "application/json"}``
(/req/core/process-execute-input-inline-object) or by reference ``{"href": URL}``
(/req/core/process-execute-inputs). :func:`unwrap` turns every input into the object itself
(fetching references), and :meth:`worker.spec.ScanSpec.parse` then checks them: the one
validator of every layer (:mod:`rayduff_kernels.validation`), so HTTP adds no checks of its
own. :func:`locate` puts the location of what it refused back into the request as the client
wrote it: ``inputs.params.value.Omega`` for a qualified value. A value fetched by reference is
validated as if given in-line
(/req/core/process-execute-input-validation) and refused at ``inputs.params.href``, with its code
but without what was fetched.

The JSON schemas (:func:`inputs_schema`) are derived from the same specifications
(:meth:`rayduff_kernels.validation.Option.json_schema`: the model's parameters, the kind's
options, the axis members; a kind's own inputs state theirs), for the OpenAPI document and the
process descriptions.
"""

from __future__ import annotations

from typing import Any, Callable, Literal, Mapping

from rayduff_kernels.model import FIELDS
from rayduff_kernels.validation import InputError
from worker.axes import AXIS_SCHEMA
from worker.kind_support.base import Kind
from worker.spec import INPUT_KEYS, input_keys

__all__ = ["InputForm", "form_of", "unwrap", "locate", "params_schema", "options_schema", "axes_schema",
           "input_schema", "inputs_schema", "JSON_MEDIA_TYPE"]

InputForm = Literal["inline", "qualified", "reference"]

JSON_MEDIA_TYPE = "application/json"

#: The members of an input given by reference (OGC link.yaml) and as a qualified value.
_REFERENCE_MEMBERS = ("href", "rel", "type", "hreflang", "title")
_QUALIFIED_MEMBERS = ("value", "mediaType")

#: Fetches the JSON value of an input given by reference: (input name, href, media type) → value.
Fetch = Callable[[str, str, "str | None"], Any]


def form_of(value: Any) -> InputForm:
    """How an input is given: a reference (an object with ``href``), a qualified value (an
    object with ``value``), or in-line (anything else)."""
    if isinstance(value, Mapping):
        if "href" in value:
            return "reference"
        if "value" in value:
            return "qualified"
    return "inline"


def _members(name: str, value: Mapping, allowed: tuple[str, ...], what: str) -> None:
    for member in value:
        if member not in allowed:
            raise InputError(("inputs", name, member), f"unknown member of {what}; known are {', '.join(allowed)}",
                             code="unknown_name")


def unwrap(inputs: Any, fetch: Fetch, keys: tuple[str, ...] = INPUT_KEYS) -> tuple[Any, dict[str, InputForm]]:
    """``inputs`` with every input given as the object itself, and each input's form.

    ``keys``: the inputs the kind takes (:func:`worker.spec.input_keys`). A reference is
    fetched (``fetch``); what is fetched must be the value itself, not another reference or
    qualified value. Raises :class:`InputError` located in the request."""
    if not isinstance(inputs, Mapping):
        return inputs, {}
    plain, forms = dict(inputs), {}
    for name in keys:
        if name not in inputs:
            continue
        value = inputs[name]
        forms[name] = form = form_of(value)
        if form == "qualified":
            _members(name, value, _QUALIFIED_MEMBERS, "a qualified value")
            media = value.get("mediaType")
            if media is not None and media != JSON_MEDIA_TYPE:
                raise InputError(("inputs", name, "mediaType"), f"must be {JSON_MEDIA_TYPE} (this input is JSON), "
                                                                 f"got {media!r}")
            plain[name] = value["value"]
        elif form == "reference":
            _members(name, value, _REFERENCE_MEMBERS, "a reference")
            href, media = value["href"], value.get("type")
            if not isinstance(href, str):
                raise InputError(("inputs", name, "href"), f"must be a URL, got {href!r}")
            if media is not None and not isinstance(media, str):
                raise InputError(("inputs", name, "type"), f"must be a media type, got {media!r}")
            fetched = fetch(name, href, media)
            if form_of(fetched) != "inline":
                raise InputError(("inputs", name, "href"), "a reference must name the value itself, not another "
                                                           "reference or a qualified value")
            plain[name] = fetched
    return plain, forms


def locate(error: InputError, forms: Mapping[str, InputForm]) -> InputError:
    """``error`` of :meth:`ScanSpec.parse` (located relative to ``inputs``; a member of
    ``inputs`` itself at ``("inputs", NAME)``) located in the request body, as the client wrote
    the input: inside the ``value`` of a qualified value; at the ``href`` of a reference.

    DESIGN CHOICE: an error inside a value fetched by reference names the reference and its
    code only, neither the member nor the value: what was fetched is never echoed back (the
    service fetched it, not the client; see :mod:`service.input_references`)."""
    loc = error.loc
    if loc[:1] == ("inputs",):
        return error
    if loc and forms.get(loc[0]) == "reference":
        return InputError(("inputs", loc[0], "href"), f"the value this reference names is not a valid {loc[0]} "
                                                      f"({error.code})", code=error.code)
    if loc and forms.get(loc[0]) == "qualified":
        loc = (loc[0], "value", *loc[1:])
    return InputError(("inputs", *loc), error.message, code=error.code, missing=error.missing)


# ---------------------------------------------------------------------- JSON schemas
def params_schema() -> dict[str, Any]:
    """Every model parameter and initial condition, optional, by public name."""
    props = {}
    for p in FIELDS:
        props[p.name] = {**p.option.json_schema(), "x-unit": p.unit, "x-symbol": p.symbol}
    return {"title": "Parameters", "description": "Fixed parameter values (the rest take their defaults).",
            "type": "object", "properties": props, "additionalProperties": False}


def options_schema(kind: Kind) -> dict[str, Any]:
    """Every option of ``kind``, optional (each has a default, or its description says how one is chosen)."""
    return {"title": f"{kind.name.capitalize()}Options",
            "description": f"Options of a {kind.name} scan; every one has a default.", "type": "object",
            "properties": {name: opt.json_schema() for name, opt in kind.options().items()},
            "additionalProperties": False}


def axes_schema(kind: Kind) -> dict[str, Any]:
    """The axes a ``kind`` takes: names allowed, how many, each an axis object."""
    schema: dict[str, Any] = {
        "type": "object",
        "propertyNames": {"enum": list(kind.axis_names)},
        "additionalProperties": AXIS_SCHEMA,
        "minProperties": kind.min_axes,
        "maxProperties": kind.max_axes,
        "description": (f"{kind.min_axes} to {kind.max_axes}" if kind.min_axes != kind.max_axes else str(kind.min_axes))
                       + " axes, by parameter name" + (f"; default {sorted(kind.default_axes)}" if kind.default_axes
                                                      else ""),
    }
    if kind.default_axes:
        schema["default"] = {k: dict(v) for k, v in kind.default_axes.items()}
    return schema


def input_schema(plain: dict[str, Any], name: str) -> dict[str, Any]:
    """An input's schema: the object itself, its qualified value, or a reference to it."""
    qualified = {"type": "object", "required": ["value"], "additionalProperties": False,
                 "properties": {"value": plain, "mediaType": {"type": "string", "enum": [JSON_MEDIA_TYPE]}},
                 "description": f"{name} as an OGC qualified value"}
    reference = {"type": "object", "required": ["href"], "additionalProperties": False,
                 "properties": {"href": {"type": "string", "description": "http(s) URL of the input's JSON value"},
                                **{m: {"type": "string"} for m in _REFERENCE_MEMBERS if m != "href"}},
                 "description": f"{name} by reference (fetched once, then checked as if given in-line)"}
    return {"oneOf": [plain, qualified, reference]}


def inputs_schema(kind: Kind) -> dict[str, Any]:
    """The ``inputs`` member of an execute request for ``kind``."""
    required = ["axes"] if kind.min_axes and not kind.default_axes else []
    required += [i.name for i in kind.inputs if i.required]
    return {"title": f"{kind.name.capitalize()}Inputs", "type": "object", "additionalProperties": False,
            "description": ", ".join(input_keys(kind)),
            "properties": {"params": input_schema(params_schema(), "params"),
                           "axes": input_schema(axes_schema(kind), "axes"),
                           "options": input_schema(options_schema(kind), "options"),
                           **{i.name: input_schema(dict(i.schema), i.name) for i in kind.inputs}},
            **({"required": required} if required else {})}
