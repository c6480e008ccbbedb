"""The small vocabulary the worker's modules speak in: blocks of a grid, stop checks, check lookups, stage tasks, the limit error, the spec a kind reads."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Protocol

import numpy as np

from rayduff_kernels.options import ScanOptions
from rayduff_kernels.validation import InputError

__all__ = ["Block", "ShouldStop", "FineLookup", "StageTask", "LimitExceeded", "CHUNK_PART", "Spec"]


class LimitExceeded(InputError):
    """The request is valid but larger than the service allows (HTTP 413)."""

    default_code = "too_large"


#: A rectangular block of a job's grid: grid dimension → the slice of its indices.
Block = Mapping[str, slice]

#: Called between blocks of a task; True means the job was dismissed and the task stops.
ShouldStop = Callable[[], bool]

#: Looks up the half-step outcomes of a block's checked points (:mod:`worker.checks`):
#: flat point indices → (checked mask, half-step outcomes of the checked ones).
FineLookup = Callable[[np.ndarray], tuple[np.ndarray, dict]]

#: The key under which a kind's ``compute_chunk`` may return, beside its variables, a dict of
#: numpy arrays that is no variable of the dataset: what the chunk found for a stage task to read
#: (an attractor catalogue). The chunk task stores it (:meth:`worker.store.JobStore.write_part`)
#: before its region.
CHUNK_PART = "__part__"


@dataclass(frozen=True)
class StageTask:
    """A task of a kind's own, after its job's chunk and check tasks (a job-level merge, a level
    of refinement): run by :meth:`worker.kind_support.base.Kind.run_stage_task` once every task in
    ``depends_on`` (task numbers of the job's plan) is done.

    ``name`` says what it is (for records and logs); ``cost`` its relative work (orders the
    tasks, never a result); ``payload`` what the kind needs to run it (JSON-able); ``level``
    the progressive level of the job's result it belongs to (levels of refinement, 1, 2, ...:
    once every task of levels up to k is done, the store reads as the map at level k; the
    chunk and check tasks are level 0), None for a task of no level (a job-level merge)."""

    name: str
    depends_on: tuple[int, ...] = ()
    cost: float = 1.0
    payload: Mapping[str, Any] = field(default_factory=dict)
    level: int | None = None


class Spec(Protocol):
    """What the kinds (and the refinement of their maps) read of one validated scan request;
    :class:`worker.spec.ScanSpec` is the implementation.

    DESIGN CHOICE: a Protocol here, below the kinds, so :mod:`worker.kind_support.base` names the
    type of the spec it is given without importing :mod:`worker.spec` (which looks kinds up in the
    registry, which imports every kind): no back-import, not even for type checking. Read-only
    properties, as the spec is frozen."""

    @property
    def kind(self) -> str: ...
    @property
    def params(self) -> dict[str, float]: ...
    @property
    def axes(self) -> dict[str, np.ndarray]: ...
    @property
    def options(self) -> dict[str, Any]: ...
    @property
    def kind_inputs(self) -> dict[str, Any]: ...
    @property
    def scan_options(self) -> ScanOptions: ...
    @property
    def shape(self) -> tuple[int, ...]: ...
    @property
    def n_points(self) -> int: ...
    @property
    def fixed(self) -> dict[str, float]: ...
