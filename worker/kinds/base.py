"""What every scan kind shares: its options, axes rules, dataset layout and block computation.

A kind is a small object (one module each under :mod:`worker.kinds`) that answers:

* which axes it takes (how many, which names, the defaults),
* which options apply (a subset of :class:`rayduff_kernels.ScanOptions`, with kind-specific
  defaults, plus a few options of its own),
* the dataset it produces (grid dimensions, trailing dimensions, variables, coordinates),
* how one block of the grid is computed with the kernels (:meth:`Kind.compute_block`).

Option descriptions, bounds and defaults come from ``ScanOptions.describe()``; nothing here
repeats them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np

from rayduff_kernels.model import FIELD_NAMES, get_field
from rayduff_kernels.options import ScanOptions

from ..planning import DEFAULT_CHUNK_MAX, DEFAULT_CHUNK_MIN, DEFAULT_CHUNK_SHARE

if TYPE_CHECKING:  # pragma: no cover
    from worker.spec import ScanSpec

__all__ = ["Option", "Variable", "Kind", "ShouldStop", "reprefix_option_error", "FRESH_OPTION", "PRESENTATION_OPTIONS"]

#: Called between blocks of a task; True means the job was dismissed and the task stops.
ShouldStop = Callable[[], bool]


@dataclass(frozen=True)
class Option:
    """One option of a kind: a ScanOptions field (``scan=True``) or one of the kind's own."""

    name: str
    type: str  # "integer" | "number" | "string" | "boolean"
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    choices: tuple[str, ...] | None = None
    scan: bool = False

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.type, "description": self.description}
        if self.default is not None:  # None: a default that depends on the request (the description says how)
            out["default"] = self.default
        if self.minimum is not None:
            out["minimum"] = self.minimum
            if self.exclusive_minimum:
                out["exclusive_minimum"] = True
        if self.maximum is not None:
            out["maximum"] = self.maximum
        if self.choices:
            out["choices"] = list(self.choices)
        return out

    def check(self, value: Any) -> Any:
        """Validate a JSON value; ``ValueError("options.NAME: ...")`` if it does not fit."""
        path = f"options.{self.name}"
        if self.type == "boolean":
            if not isinstance(value, bool):
                raise ValueError(f"{path}: must be true or false, got {value!r}")
            return value
        if self.type == "string":
            if not isinstance(value, str):
                raise ValueError(f"{path}: must be a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ValueError(f"{path}: must be one of {', '.join(self.choices)}, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{path}: must be a number, got {value!r}")
        if self.type == "integer":
            if not isinstance(value, int):
                raise ValueError(f"{path}: must be an integer, got {value!r}")
        elif not math.isfinite(value):
            raise ValueError(f"{path}: must be finite (got NaN or infinity)")
        else:
            value = float(value)
        lo, hi = self.minimum, self.maximum
        if lo is not None and (value < lo or (self.exclusive_minimum and value == lo)):
            raise ValueError(f"{path}: must be {'>' if self.exclusive_minimum else '>='} {lo}, got {value!r}")
        if hi is not None and value > hi:
            raise ValueError(f"{path}: must be <= {hi}, got {value!r}")
        return value


def scan_option(name: str, default: Any = None) -> Option:
    """The ScanOptions field ``name`` as an :class:`Option` (optionally with another default)."""
    d = ScanOptions.describe()[name]
    return Option(
        name=name,
        type=d["type"],
        default=d["default"] if default is None else default,
        description=d["description"],
        minimum=d.get("minimum"),
        maximum=d.get("maximum"),
        exclusive_minimum=bool(d.get("exclusive_minimum", False)),
        choices=tuple(d["choices"]) if d.get("choices") else None,
        scan=True,
    )


def reprefix_option_error(exc: ValueError) -> ValueError:
    """``"'samples': must be ..."`` (a ScanOptions message) → ``"options.samples: must be ..."``."""
    msg = str(exc)
    if msg.startswith("'") and "': " in msg:
        name, rest = msg[1:].split("': ", 1)
        return ValueError(f"options.{name}: {rest}")
    return ValueError(f"options: {msg}")


CHUNK_OPTION = Option(
    "chunk_points", "integer", None,
    "grid points (trajectories) per chunk, i.e. per dask task and zarr chunk; changes how the work is "
    f"split, never the result. Default: 1/{DEFAULT_CHUNK_SHARE} of the grid's points, at least "
    f"{DEFAULT_CHUNK_MIN} and at most {DEFAULT_CHUNK_MAX}",
    minimum=1, maximum=10**7,
)

FRESH_OPTION = Option(
    "fresh", "boolean", False,
    "compute the scan anew even when a stored result of the same request (same inputs, same "
    "computing code) exists; by default such a request is served from that result at once. Never "
    "changes the result",
)

#: Options that change neither the result nor its layout (left out of the result-cache key).
PRESENTATION_OPTIONS = frozenset({FRESH_OPTION.name})


@dataclass(frozen=True)
class Variable:
    """A data variable of a kind's dataset."""

    name: str
    dims: tuple[str, ...]
    dtype: str
    attrs: Mapping[str, Any] = field(default_factory=dict)


class Kind:
    """Base class of the scan kinds; subclasses fill the class attributes and the hooks."""

    name: str = ""
    title: str = ""
    description: str = ""
    min_axes: int = 1
    max_axes: int = 2
    #: Names an axis may take (public parameter or initial-condition names).
    axis_names: tuple[str, ...] = FIELD_NAMES
    #: Axes used when a request gives none (None: axes are required).
    default_axes: Mapping[str, Mapping[str, Any]] | None = None
    #: ScanOptions fields this kind offers, with its own defaults where given (name → default or None).
    scan_options: Mapping[str, Any] = {}
    #: ScanOptions values the kind sets itself (not offered to requests).
    fixed_scan_options: Mapping[str, Any] = {}
    #: Options of the kind itself (not ScanOptions fields).
    extra_options: tuple[Option, ...] = ()
    #: Where a grid dimension is cut into chunks, chunk lengths are multiples of this if possible.
    align: int = 1
    #: The variable each chunk task writes after all the others (:meth:`worker.store.JobStore.write_region`):
    #: where it reads missing the point is not computed yet, where it reads present every other
    #: variable of the point was written too. One that is never NaN once computed.
    marker: str = ""
    #: Whether the kernels' half-step resolution check applies (then it runs as the job's check
    #: tasks, :mod:`worker.checks`, and ``compute_block`` gets their outcomes as ``fine``).
    resolution_check: bool = False

    # ---------------------------------------------------------------- options
    def options(self) -> dict[str, Option]:
        cached = self.__dict__.get("_options")
        if cached is None:
            cached = {name: scan_option(name, default) for name, default in self.scan_options.items()}
            for opt in self.extra_options + (CHUNK_OPTION, FRESH_OPTION):
                cached[opt.name] = opt
            self.__dict__["_options"] = cached
        return cached

    def describe_options(self) -> dict[str, dict[str, Any]]:
        return {name: opt.describe() for name, opt in self.options().items()}

    def resolve_options(self, given: Mapping[str, Any] | None) -> dict[str, Any]:
        """Validate ``given`` against this kind's options and fill in the defaults."""
        given = dict(given or {})
        offered = self.options()
        for name in given:
            if name not in offered:
                known = ", ".join(sorted(offered))
                raise ValueError(f"options.{name}: unknown option for kind {self.name}; known are {known}")
        out = {name: opt.check(given[name]) if name in given else opt.default for name, opt in offered.items()}
        self.adjust_defaults(out, given)
        self.scan_options_for(out)  # cross-field checks of ScanOptions (e.g. samples <= periods)
        return out

    def adjust_defaults(self, resolved: dict[str, Any], given: Mapping[str, Any]) -> None:
        """Hook: change defaults that depend on other options (in place)."""

    def scan_options_for(self, options: Mapping[str, Any]) -> ScanOptions:
        """The :class:`ScanOptions` the kernels get for these (resolved) options."""
        values = {name: options[name] for name, opt in self.options().items() if opt.scan}
        values.update(self.fixed_scan_options)
        try:
            return ScanOptions.from_mapping(values)
        except ValueError as exc:
            raise reprefix_option_error(exc) from None

    # ---------------------------------------------------------------- axes
    def check_axes(self, axes: Mapping[str, Any]) -> None:
        """Raise ``ValueError`` naming ``axes`` or ``axes.NAME`` when the axes do not suit the kind."""
        n = len(axes)
        if not (self.min_axes <= n <= self.max_axes):
            want = str(self.min_axes) if self.min_axes == self.max_axes else f"{self.min_axes} to {self.max_axes}"
            raise ValueError(f"axes: kind {self.name} takes {want} axes, got {n}")
        for name in axes:
            try:
                get_field(name)
            except ValueError:
                raise ValueError(f"axes.{name}: unknown parameter {name!r}; known are {', '.join(FIELD_NAMES)}") from None
            if name not in self.axis_names:
                raise ValueError(f"axes.{name}: not an axis of kind {self.name}; allowed are {', '.join(self.axis_names)}")

    # ---------------------------------------------------------------- dataset layout
    def grid_dims(self, spec: "ScanSpec") -> dict[str, int]:
        """The dimensions the job is planned (chunked) over, in order, with their lengths."""
        return {name: len(values) for name, values in spec.axes.items()}

    def unsplit_dims(self, spec: "ScanSpec") -> tuple[str, ...]:
        """Grid dimensions that must not be split across chunks (e.g. a sequential sweep)."""
        return ()

    def step_dim(self, spec: "ScanSpec") -> str | None:
        """The grid dimension whose values change the kernels' steps per period, if any
        (chunks are cut so that its points of one step count are whole lockstep blocks)."""
        return None

    def trailing_dims(self, spec: "ScanSpec") -> dict[str, int]:
        """Dimensions after the grid ones (sample, branch, time…), never chunked."""
        return {}

    def variables(self, spec: "ScanSpec") -> list[Variable]:
        raise NotImplementedError

    def coords(self, spec: "ScanSpec") -> dict[str, tuple[tuple[str, ...], np.ndarray, dict[str, Any]]]:
        """Coordinates: every axis as a dimension coordinate named after it."""
        return {name: ((name,), values, axis_attrs(name)) for name, values in spec.axes.items()}

    def compute_block(self, spec: "ScanSpec", block: Mapping[str, slice], should_stop: ShouldStop, **kw):
        """Compute the variables over ``block`` (grid dim → slice); None if stopped (dismissed).

        Kinds with :attr:`resolution_check` take ``fine``: the lookup of the check tasks' outcomes."""
        raise NotImplementedError


def axis_attrs(name: str) -> dict[str, Any]:
    """CF attributes of a coordinate named after a model parameter."""
    f = get_field(name)
    return {"long_name": f.long_name, "units": f.unit, "description": f.description}
