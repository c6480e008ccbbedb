"""The small vocabulary the worker's modules speak in: blocks of a grid, stop checks, check lookups."""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np

__all__ = ["Block", "ShouldStop", "FineLookup"]

#: A rectangular block of a job's grid: grid dimension → the slice of its indices.
Block = Mapping[str, slice]

#: Called between blocks of a task; True means the job was dismissed and the task stops.
ShouldStop = Callable[[], bool]

#: Looks up the half-step outcomes of a block's checked points (:mod:`worker.checks`):
#: flat point indices → (checked mask, half-step outcomes of the checked ones).
FineLookup = Callable[[np.ndarray], tuple[np.ndarray, dict]]
