"""The half-step resolution check of a job, run once for the whole job instead of per chunk.

The kernels' check recomputes a sample of points at half the step (``options.check``,
``options.check_fraction``; :func:`rayduff_kernels.check_selection` chooses them from each
point's own inputs, so the sample is the same however the grid is cut).

DESIGN CHOICE: a chunk that checked its own points ran each step-count group of its ~10 %
sample as a padded lockstep block (64 lanes) at twice the steps: with 256-point chunks the
check cost about as much as the chunk itself, twice the kernels' own cost over the whole grid
(benchmarks/scaling.py). So the job's check points are collected over the whole grid, grouped
by steps per period and cut into *check tasks* of whole lockstep blocks. A check task writes
the half-step outcome of its points as a record in the job's store
(:meth:`worker.store.JobStore.write_check`); the chunk task that owns a point compares its own
outcome against it (:func:`rayduff_kernels.resolution_agreement`) and stores ``resolved`` with
the rest of its chunk. A chunk task therefore runs after the check tasks of its points (the
service submits it once they are done, :meth:`worker.planning.Plan.checks_of`). The result is bit-identical to the
kernels called on the whole grid at once.

Point indices here are flat, C order over the plan's grid shape.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from rayduff_kernels import LANES, CHECK_KEYS, check_selection, half_step, steps_per_period

from .grid import coordinates, omegas, point_params, slabs
from .kind_support.simulation import SUBBLOCK_POINTS
from .types import ShouldStop

__all__ = ["check_parts", "compute_check", "fine_for", "pooled"]


def pooled(spec) -> bool:
    """Whether ``spec``'s resolution check runs as check tasks (a simulate-based kind with a
    check, :meth:`worker.kind_support.base.Kind.pools_check`)."""
    return spec.kind_obj.pools_check(spec) and spec.scan_options.check != "none"


def check_parts(spec, shape: tuple[int, ...], part_points: int) -> tuple[np.ndarray, ...]:
    """The job's check points (flat indices), grouped by steps per period and cut into parts of at
    most ``part_points`` (the chunk size; rounded down to whole lockstep blocks, at
    least one).

    The grid is walked in slabs of ~10^5 points, so a 10^7-point job never holds its whole
    parameter table at once (a 10^6-point grid takes ~0.2 s)."""
    options = spec.scan_options
    # DESIGN CHOICE: parts of up to a chunk's points, not fewer: each part's kernel call ends in
    # a drain (its last long orbits stepping in a part-empty lane set), paid once per part. At
    # benchmarks/scaling.py's map, 5 parts of at most a quarter chunk (192 points) took 1.29 s
    # in one process against 1.16 s as 4 parts (its 4 step counts), and the service's overhead
    # over the direct call fell from 22 % to 6 % (issue 20). A chunk waits for the check tasks
    # of its points, so the first chunks start later; the check tasks run first either way.
    size = max(LANES, (part_points // LANES) * LANES)
    found_idx, found_steps = [], []
    for _, block in slabs(spec, shape):
        idx, params = point_params(spec, block, shape)
        if idx.size == 0:
            continue
        sel = check_selection(params, options)
        sel = np.broadcast_to(sel, idx.shape)
        if sel.any():
            Omega = omegas(spec, params, idx.size)[sel]
            found_idx.append(idx[sel])
            found_steps.append(steps_per_period(Omega, options))
    if not found_idx:
        return ()
    idx = np.concatenate(found_idx)
    steps = np.concatenate(found_steps)
    order = np.lexsort((idx, steps))
    idx, steps = idx[order], steps[order]
    parts = []
    cuts = np.flatnonzero(np.diff(steps)) + 1
    for group in np.split(idx, cuts):
        for lo in range(0, group.size, size):
            parts.append(group[lo:lo + size])
    return tuple(parts)


def compute_check(spec, indices: np.ndarray, shape: tuple[int, ...], should_stop: ShouldStop) -> dict[str, np.ndarray] | None:
    """The half-step outcome (``CHECK_KEYS`` and ``step``) of the points ``indices``, with
    ``index``; None if stopped (the job was dismissed)."""
    tangents = spec.kind_obj.tangents
    parts: dict[str, list[np.ndarray]] = {}
    for lo in range(0, indices.size, SUBBLOCK_POINTS):
        if should_stop():
            return None
        sub = indices[lo:lo + SUBBLOCK_POINTS]
        params = dict(spec.params)
        params.update(coordinates(spec, sub, shape))
        out = half_step(params, spec.scan_options, tangents=tangents)
        for k, a in out.items():
            parts.setdefault(k, []).append(np.asarray(a))
    result = {k: np.concatenate(v, axis=0) for k, v in parts.items()}
    result["index"] = np.asarray(indices, dtype=np.int64)
    return result


def fine_for(indices: np.ndarray, records: Mapping[int, Mapping[str, np.ndarray]]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Which of ``indices`` were checked, and their half-step outcomes from the check ``records``
    (part → arrays as written by :func:`compute_check`), in the order of ``indices``."""
    if not records:
        return np.zeros(indices.shape, dtype=bool), {}
    all_idx = np.concatenate([r["index"] for r in records.values()])
    order = np.argsort(all_idx, kind="stable")
    sorted_idx = all_idx[order]
    pos = np.searchsorted(sorted_idx, indices)
    pos_c = np.minimum(pos, sorted_idx.size - 1)
    hit = sorted_idx[pos_c] == indices
    take = order[pos_c[hit]]
    fine = {}
    for k in (*CHECK_KEYS, "step"):
        fine[k] = np.concatenate([np.asarray(r[k]) for r in records.values()], axis=0)[take]
    return hit, fine
