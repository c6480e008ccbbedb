"""Axis specifications: ``{start, stop, num}`` or ``{values: [...]}`` → 1-D float64 arrays.

An axis names one public parameter (``F``, ``lambda``, …) or an initial condition (``x0``,
``v0``) and gives the values it is scanned over. ``{start, stop, num}`` is ``numpy.linspace``
with both ends included; ``{values: [...]}`` is taken as given (finite, at least one).

Every error is a ``ValueError`` whose message starts with the dotted field path, for example
``"axes.F.num: must be >= 1"``, so the HTTP layer can name the field.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from rayduff_kernels.model import FIELD_NAMES, get_field

__all__ = ["axis_length", "axis_values", "normalize_axis", "public_field"]

_RANGE_KEYS = frozenset({"start", "stop", "num"})
_VALUES_KEYS = frozenset({"values"})


def _number(path: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{path}: must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{path}: must be finite (got NaN or infinity)")
    return value


def _check_keys(path: str, spec: Mapping[str, Any]) -> str:
    keys = set(spec)
    if keys == _VALUES_KEYS:
        return "values"
    if keys == _RANGE_KEYS:
        return "range"
    extra = sorted(keys - _RANGE_KEYS - _VALUES_KEYS)
    if extra:
        raise ValueError(f"{path}.{extra[0]}: unknown key; an axis is {{start, stop, num}} or {{values}}")
    if "values" in keys:
        raise ValueError(f"{path}: give either values or start, stop and num, not both")
    missing = sorted(_RANGE_KEYS - keys)
    raise ValueError(f"{path}.{missing[0]}: required")


def axis_length(name: str, spec: Any) -> int:
    """The number of values of an axis, validating only its shape (cheap: no array is built).

    Used to enforce the points-per-job limit before any memory is allocated.
    """
    path = f"axes.{name}"
    if not isinstance(spec, Mapping):
        raise ValueError(f"{path}: must be an object {{start, stop, num}} or {{values: [...]}}")
    form = _check_keys(path, spec)
    if form == "values":
        values = spec["values"]
        if not isinstance(values, (list, tuple)):
            raise ValueError(f"{path}.values: must be a list of numbers")
        if len(values) < 1:
            raise ValueError(f"{path}.values: must hold at least 1 value")
        return len(values)
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int):
        if isinstance(num, float) and num.is_integer():
            raise ValueError(f"{path}.num: must be an integer, got {num!r}")
        raise ValueError(f"{path}.num: must be an integer, got {num!r}")
    if num < 1:
        raise ValueError(f"{path}.num: must be >= 1, got {num}")
    return num


def public_field(path: str, name: str, *, list_known: bool = False):
    """The model field called ``name`` in its public spelling; ``ValueError`` naming ``path``."""
    try:
        field = get_field(name)
    except ValueError:
        known = f"; known are {', '.join(FIELD_NAMES)}" if list_known else ""
        raise ValueError(f"{path}: unknown parameter {name!r}{known}") from None
    if field.name != name:
        raise ValueError(f"{path}: spell it {field.name!r}")
    return field


def axis_values(name: str, spec: Any) -> np.ndarray:
    """Validate one axis and return its values as a float64 array.

    ``name`` must be a public parameter or initial-condition name; a parameter that must be
    positive (Omega) must be positive everywhere on the axis.
    """
    path = f"axes.{name}"
    field = public_field(path, name)
    n = axis_length(name, spec)
    if "values" in spec:
        values = np.array([_number(f"{path}.values[{i}]", v) for i, v in enumerate(spec["values"])], dtype=np.float64)
        where = f"{path}.values"
    else:
        start = _number(f"{path}.start", spec["start"])
        stop = _number(f"{path}.stop", spec["stop"])
        values = np.linspace(start, stop, n, dtype=np.float64)
        if not np.all(np.isfinite(values)):
            raise ValueError(f"{path}: values overflow to infinity")
        where = f"{path}.start" if start <= 0 else f"{path}.stop"
    if field.positive and np.any(values <= 0):
        raise ValueError(f"{where}: {name} must be > 0 everywhere on the axis")
    assert values.shape == (n,)
    return values


def normalize_axis(name: str, spec: Mapping[str, Any]) -> dict[str, Any]:
    """The axis as plain JSON (ints and floats), in the form it was given."""
    if "values" in spec:
        return {"values": [float(v) for v in spec["values"]]}
    return {"start": float(spec["start"]), "stop": float(spec["stop"]), "num": int(spec["num"])}
