"""Axis specifications: ``{start, stop, num}`` or ``{values: [...]}`` → 1-D float64 arrays.

An axis names one public parameter (``F``, ``lambda``, …) or an initial condition (``x0``,
``v0``) and gives the values it is scanned over. ``{start, stop, num}`` is ``numpy.linspace``
with both ends included; ``{values: [...]}`` is taken as given (finite, at least one).

Every error is an :class:`~rayduff_kernels.validation.InputError` located at the offending
member (``("axes", "F", "num")``), rendered ``"axes.F.num: must be >= 1"``; a value is checked
against its parameter's own :class:`~rayduff_kernels.validation.Option` (Omega > 0).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from rayduff_kernels.model import FIELD_NAMES, get_field
from rayduff_kernels.validation import InputError, Option

__all__ = ["axis_length", "axis_values", "normalize_axis", "public_field", "AXIS_SCHEMA"]

_RANGE_KEYS = ("start", "stop", "num")
_VALUES_KEYS = ("values",)

#: The members of an axis, as input specifications (their checks and their JSON schema).
START = Option("start", "number", None, "first value")
STOP = Option("stop", "number", None, "last value (included)")
NUM = Option("num", "integer", None, "number of values, >= 1", minimum=1)


def _loc(name: str, *rest) -> tuple:
    return ("axes", name, *rest)


def _form(name: str, spec: Mapping[str, Any]) -> str:
    keys = set(spec)
    if keys == set(_VALUES_KEYS):
        return "values"
    if keys == set(_RANGE_KEYS):
        return "range"
    extra = sorted(keys - set(_RANGE_KEYS) - set(_VALUES_KEYS))
    if extra:
        raise InputError(_loc(name, extra[0]), "unknown key; an axis is {start, stop, num} or {values}",
                         code="unknown_name")
    if "values" in keys:
        raise InputError(_loc(name), "give either values or start, stop and num, not both", code="conflict")
    missing = [k for k in _RANGE_KEYS if k not in keys]
    raise InputError(_loc(name, missing[0]), "required", missing=True)


def axis_length(name: str, spec: Any) -> int:
    """The number of values of an axis, validating only its shape (cheap: no array is built).

    Used to enforce the points-per-job limit before any memory is allocated.
    """
    if not isinstance(spec, Mapping):
        raise InputError(_loc(name), "must be an object {start, stop, num} or {values: [...]}")
    if _form(name, spec) == "values":
        values = spec["values"]
        if not isinstance(values, (list, tuple)):
            raise InputError(_loc(name, "values"), "must be a list of numbers")
        if len(values) < 1:
            raise InputError(_loc(name, "values"), "must hold at least 1 value", code="out_of_range")
        return len(values)
    return NUM.check(spec["num"], _loc(name, "num"))


def public_field(loc: tuple, name: str, *, list_known: bool = False):
    """The model field called ``name`` in its public spelling; :class:`InputError` at ``loc``."""
    try:
        field = get_field(name)
    except InputError:
        known = f"; known are {', '.join(FIELD_NAMES)}" if list_known else ""
        raise InputError(loc, f"unknown parameter {name!r}{known}", code="unknown_name") from None
    if field.name != name:
        raise InputError(loc, f"spell it {field.name!r}", code="unknown_name")
    return field


def axis_values(name: str, spec: Any) -> np.ndarray:
    """Validate one axis and return its values as a float64 array.

    ``name`` must be a public parameter or initial-condition name; a parameter that must be
    positive (Omega) must be positive everywhere on the axis.
    """
    field = public_field(_loc(name), name)
    n = axis_length(name, spec)
    number = field.option.renamed(name, minimum=None, exclusive_minimum=False)  # finite; bounds below
    if "values" in spec:
        values = np.array([number.check(v, _loc(name, "values", i)) for i, v in enumerate(spec["values"])],
                          dtype=np.float64)
        where = _loc(name, "values")
    else:
        start = number.check(spec["start"], _loc(name, "start"))
        stop = number.check(spec["stop"], _loc(name, "stop"))
        values = np.linspace(start, stop, n, dtype=np.float64)
        if not np.all(np.isfinite(values)):
            raise InputError(_loc(name), "values overflow to infinity")
        where = _loc(name, "start" if start <= 0 else "stop")
    opt = field.option
    if opt.minimum is not None and np.any(values < opt.minimum if not opt.exclusive_minimum else values <= opt.minimum):
        raise InputError(where, f"{name} must be {'>' if opt.exclusive_minimum else '>='} {opt.minimum:g} "
                                "everywhere on the axis", code="out_of_range")
    assert values.shape == (n,)
    return values


def normalize_axis(name: str, spec: Mapping[str, Any]) -> dict[str, Any]:
    """The axis as plain JSON (ints and floats), in the form it was given."""
    if "values" in spec:
        return {"values": [float(v) for v in spec["values"]]}
    return {"start": float(spec["start"]), "stop": float(spec["stop"]), "num": int(spec["num"])}


#: The JSON schema of one axis: one of the two forms, nothing else.
AXIS_SCHEMA: dict[str, Any] = {
    "title": "Axis",
    "description": "One scanned axis: {start, stop, num} (both ends included) or {values: [...]}.",
    "type": "object",
    "properties": {
        "start": START.json_schema(),
        "stop": STOP.json_schema(),
        "num": NUM.json_schema(),
        "values": {"type": "array", "items": {"type": "number"}, "minItems": 1,
                   "description": "the values, instead of start/stop/num"},
    },
    "additionalProperties": False,
    "oneOf": [{"required": ["values"], "not": {"anyOf": [{"required": [k]} for k in _RANGE_KEYS]}},
              {"required": list(_RANGE_KEYS), "not": {"required": ["values"]}}],
}
