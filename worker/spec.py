"""ScanSpec: one validated scan request (kind, fixed parameters, axes, options, the kind's own inputs).

:meth:`ScanSpec.parse` takes the ``inputs`` object of an execution request (plain JSON)
and either returns a spec or raises :class:`~rayduff_kernels.validation.InputError` located
at the offending member, relative to ``inputs`` (``("axes", "F", "num")``, rendered
``"axes.F.num: must be >= 1"``); an unknown member of ``inputs`` itself is located at
``("inputs", NAME)``. A kind may take inputs of its own beside the three
(:class:`~worker.kind_support.base.KindInput`, e.g. a continuation's ``seeds``), checked here too. A spec goes
to the ledger and to every task as :meth:`to_json` and comes back with :meth:`from_json`;
the axis arrays are rebuilt from their specification, so they are the same everywhere.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from rayduff_kernels.model import DEFAULTS, FIELD_NAMES
from rayduff_kernels.options import ScanOptions
from rayduff_kernels.validation import InputError

from . import refinement
from .axes import axis_length, axis_values, normalize_axis, public_field
from .chunking import default_chunk_points
from .registry import get_kind
from .kind_support.base import Kind
from .types import LimitExceeded

__all__ = ["ScanSpec", "LimitExceeded", "INPUT_KEYS", "input_keys"]

#: The members of every execution request's ``inputs``.
INPUT_KEYS = ("params", "axes", "options")


def input_keys(kind: Kind) -> tuple[str, ...]:
    """The members a request's ``inputs`` may have for ``kind``: the three, then its own."""
    return INPUT_KEYS + tuple(i.name for i in kind.inputs)


def _check_param(name: str, value: Any) -> float:
    loc = ("params", name)
    return public_field(loc, name, list_known=True).option.check(value, loc)


@dataclass(frozen=True, eq=False)
class ScanSpec:
    kind: str
    #: Fixed parameters the request gave (public names); the rest take the model defaults.
    params: dict[str, float]
    #: Scanned axes in request order: name → float64 values.
    axes: dict[str, np.ndarray]
    #: The axes as given (normalized JSON), from which :attr:`axes` is rebuilt.
    axes_request: dict[str, dict[str, Any]]
    #: Every option of the kind, defaults filled in.
    options: dict[str, Any]
    #: Options exactly as the request gave them.
    options_request: dict[str, Any] = field(default_factory=dict)
    #: The kind's own inputs (:attr:`Kind.inputs`), normalised (plain JSON), defaults filled in.
    kind_inputs: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ parse
    @classmethod
    def parse(
        cls,
        kind: str,
        inputs: Mapping[str, Any] | None,
        *,
        max_points: int | None = None,
    ) -> "ScanSpec":
        k = get_kind(kind)
        if inputs is None:
            inputs = {}
        if not isinstance(inputs, Mapping):
            raise InputError(("inputs",), "must be an object with params, axes and options")
        keys = input_keys(k)
        for key in inputs:
            if key not in keys:
                raise InputError(("inputs", key), f"unknown input; known are {', '.join(keys)}", code="unknown_name")
        params_in = inputs.get("params") or {}
        axes_in = inputs.get("axes")
        options_in = inputs.get("options") or {}
        for key, value in (("params", params_in), ("options", options_in)):
            if not isinstance(value, Mapping):
                raise InputError((key,), "must be an object")
        if axes_in is None or (isinstance(axes_in, Mapping) and not axes_in and k.default_axes):
            axes_in = dict(k.default_axes or {})
        if not isinstance(axes_in, Mapping):
            raise InputError(("axes",), "must be an object mapping parameter names to axes")

        params = {name: _check_param(name, value) for name, value in params_in.items()}
        k.check_axes(axes_in)
        for name in axes_in:
            if name in params:
                raise InputError(("axes", name), "also given in params; a parameter is either fixed or scanned",
                                 code="conflict")
        # the options first (cheap, and a request wrong in them is a 422 whatever its size), then the
        # size limit from the lengths alone, before any array is built
        options = k.resolve_options(options_in)
        lengths = {name: axis_length(name, spec) for name, spec in axes_in.items()}
        points = math.prod(lengths.values())
        if max_points is not None and points > max_points:
            biggest = max(lengths, key=lengths.get) if lengths else None
            where = ("axes", biggest, "num" if biggest and "num" in axes_in[biggest] else "values")
            raise LimitExceeded(where, f"the scan has {points} points, more than this service's limit of "
                                       f"{max_points} per job")
        axes = {name: axis_values(name, spec) for name, spec in axes_in.items()}
        k.check_request(lengths, options)
        if max_points is not None:
            k.check_limit(lengths, options, max_points)
        if options.get("chunk_points") is None:  # its default depends on the grid (and on refinement)
            refining = k.refine_by and options.get(refinement.REFINE.name)
            options["chunk_points"] = refinement.default_chunk_points(options) if refining else default_chunk_points(points)
        own = {}
        for item in k.inputs:
            if item.name in inputs:
                own[item.name] = item.check(inputs[item.name], (item.name,))
            elif item.required:
                raise InputError(("inputs", item.name), f"required by kind {k.name}: {item.description}", missing=True)
            else:
                own[item.name] = item.default
        k.check_inputs(own, params, options)
        return cls(
            kind=k.name,
            params=params,
            axes=axes,
            axes_request={name: normalize_axis(name, spec) for name, spec in axes_in.items()},
            options=options,
            options_request=dict(options_in),
            kind_inputs=own,
        )

    # ------------------------------------------------------------------ derived
    @property
    def kind_obj(self) -> Kind:
        return get_kind(self.kind)

    @property
    def scan_options(self) -> ScanOptions:
        return self.kind_obj.scan_options_for(self.options)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    @property
    def n_points(self) -> int:
        return math.prod(self.shape)

    @property
    def fixed(self) -> dict[str, float]:
        """Every model input not varied (scanned, continued): the given values, else the defaults (public names)."""
        varied = self.kind_obj.varied(self)
        return {name: float(self.params.get(name, DEFAULTS[name])) for name in FIELD_NAMES if name not in varied}

    # ------------------------------------------------------------------ JSON
    def to_json(self) -> dict[str, Any]:
        """The spec as plain JSON: ``{"kind", "inputs": {params, axes, options}, "axis_order"}``.

        Options are as the request gave them, the kind's own inputs normalised; ``axis_order``
        keeps the order of the axes (it fixes the dimension order) even where the JSON is stored
        with sorted keys.
        """
        return {
            "kind": self.kind,
            "inputs": {"params": dict(self.params), "axes": dict(self.axes_request), "options": dict(self.options_request),
                       **self.kind_inputs},
            "axis_order": list(self.axes),
        }

    def dumps(self) -> str:
        return json.dumps(self.to_json())

    @classmethod
    def from_json(cls, data: Mapping[str, Any] | str) -> "ScanSpec":
        if isinstance(data, str):
            data = json.loads(data)
        inputs = dict(data["inputs"])
        order = data.get("axis_order")
        if order is not None and inputs.get("axes") is not None:
            axes = inputs["axes"]
            if sorted(order) != sorted(axes):
                raise InputError(("axis_order",), "does not name the axes")
            inputs["axes"] = {name: axes[name] for name in order}
        return cls.parse(data["kind"], inputs)

