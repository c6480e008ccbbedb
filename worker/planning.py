"""Chunk planning: the job's grid cut into blocks that are exactly the zarr chunks.

Every variable of a job is chunked the same way along the grid dimensions and not at all
along its trailing dimensions (sample, branch, time…), so one planned chunk is one zarr
chunk of every variable: a task writes whole zarr chunks and no two tasks touch the same
one. Chunks are numbered in C order over the chunk grid.

A job's tasks are its chunks (task ``i < n_chunks`` computes chunk ``i``), then its check
tasks (task ``n_chunks + k`` runs check part ``k``, :mod:`worker.checks`), then its kind's own
stage tasks (:class:`~worker.types.StageTask`, :meth:`worker.kind_support.base.Kind.stage_tasks`: a
job-level merge, levels of refinement). A task runs once the tasks it depends on are done
(:meth:`Plan.depends_on`: a chunk task on the check tasks of its points, a stage task on what
it names). :attr:`Plan.order` is the order to run them in: longest first, dependencies first.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Iterator, Mapping

import numpy as np

from rayduff_kernels import steps_per_period

from .checks import check_parts, pooled
from .chunking import choose_chunks, chunk_grid, chunk_slices, square_chunks
from .refinement import level_stride, refined
from .types import StageTask

__all__ = ["Plan", "plan"]


@dataclass(frozen=True)
class Plan:
    """How a job is cut: grid ``dims`` of lengths ``shape`` in zarr chunks of lengths ``chunks``,
    and ``checks``, the flat point indices (C order over ``shape``) of each check part.

    ``weights``: for a dimension whose values change the work per point (Omega: the steps per
    period), the relative cost of each of its values; a point's cost is the product over its
    dimensions (1 where none is given). It decides :attr:`order` only, never a result."""

    dims: tuple[str, ...]
    shape: tuple[int, ...]
    chunks: tuple[int, ...]
    checks: tuple[np.ndarray, ...] = field(default=(), compare=False, repr=False)
    weights: Mapping[str, np.ndarray] = field(default_factory=dict, compare=False, repr=False)
    stages: tuple[StageTask, ...] = field(default=(), compare=False, repr=False)

    @property
    def n_tasks(self) -> int:
        """Chunk tasks, then check tasks, then stage tasks."""
        return self.n_chunks + len(self.checks) + len(self.stages)

    @property
    def first_stage(self) -> int:
        """The task number of the first stage task."""
        return self.n_chunks + len(self.checks)

    @property
    def levels(self) -> tuple[tuple[int, ...], ...]:
        """The tasks of each progressive level of the job's result (:attr:`StageTask.level`):
        level 0 the chunk and check tasks, level k the stage tasks of level k; empty for a job
        whose stage tasks have no levels (its result is only ever whole)."""
        cached = self.__dict__.get("_levels_cache")
        if cached is None:
            numbered = sorted({st.level for st in self.stages if st.level is not None})
            if numbered and numbered != list(range(1, len(numbered) + 1)):
                raise ValueError(f"stage task levels must be 1, 2, ..., got {numbered}")
            cached = tuple([tuple(range(self.first_stage))] + [
                tuple(self.first_stage + i for i, st in enumerate(self.stages) if st.level == k) for k in numbered
            ]) if numbered else ()
            object.__setattr__(self, "_levels_cache", cached)
        return cached

    def level_of(self, task: int) -> int:
        """The progressive level task ``task`` belongs to (:attr:`levels`; 0 where there are none,
        and for a stage task of no level: it comes after every level)."""
        cached = self.__dict__.get("_level_of_cache")
        if cached is None:
            cached = {t: k for k, tasks in enumerate(self.levels) for t in tasks}
            object.__setattr__(self, "_level_of_cache", cached)
        return cached.get(task, len(self.levels) if self.is_stage(task) else 0)

    def is_check(self, task: int) -> bool:
        return self.n_chunks <= task < self.first_stage

    def is_stage(self, task: int) -> bool:
        return self.first_stage <= task < self.n_tasks

    def stage(self, task: int) -> StageTask:
        """The stage task numbered ``task``."""
        if not self.is_stage(task):
            raise IndexError(f"task {task} is not a stage task of this plan")
        return self.stages[task - self.first_stage]

    def depends_on(self, task: int) -> tuple[int, ...]:
        """The tasks that must be done before ``task`` runs."""
        if self.is_stage(task):
            return self.stage(task).depends_on
        if self.is_check(task):
            return ()
        return self.checks_of(task)

    def check_part(self, task: int) -> np.ndarray:
        """The flat point indices of check task ``task``."""
        if not self.is_check(task):
            raise IndexError(f"task {task} is not a check task of this plan")
        return self.checks[task - self.n_chunks]

    def checks_of(self, chunk: int) -> tuple[int, ...]:
        """The check tasks (task numbers) holding points of chunk ``chunk``."""
        return self._chunk_checks().get(chunk, ())

    def _chunk_checks(self) -> dict[int, tuple[int, ...]]:
        cached = self.__dict__.get("_chunk_checks_cache")
        if cached is None:
            found: dict[int, set[int]] = {}
            for k, idx in enumerate(self.checks):
                multi = np.unravel_index(idx, self.shape)
                chunk_multi = [m // c for m, c in zip(multi, self.chunks)]
                for ch in np.unique(np.ravel_multi_index(chunk_multi, self.grid)):
                    found.setdefault(int(ch), set()).add(self.n_chunks + k)
            cached = {ch: tuple(sorted(ks)) for ch, ks in found.items()}
            object.__setattr__(self, "_chunk_checks_cache", cached)
        return cached

    def cost(self, task: int) -> float:
        """The relative work of task ``task`` (points times their weights; a check point counts
        twice: it runs at half the step)."""
        if self.is_stage(task):
            return float(self.stage(task).cost)
        if self.is_check(task):
            idx = self.check_part(task)
            multi = np.unravel_index(idx, self.shape)
            total = np.ones(idx.shape)
            for dim, m in zip(self.dims, multi):
                if dim in self.weights:
                    total = total * np.asarray(self.weights[dim])[m]
            return 2.0 * float(total.sum())
        total = 1.0
        for dim, s in self.block(task).items():
            w = self.weights.get(dim)
            total *= float(np.sum(np.asarray(w)[s])) if w is not None else float(s.stop - s.start)
        return total

    @property
    def order(self) -> tuple[int, ...]:
        """Every task number, in the order to run them: chunk tasks longest first (ties in task
        order), each chunk's check tasks before it: check tasks first, in the order of the first
        chunk each is needed by (then longest first).

        DESIGN CHOICE: longest first, so the last tasks of a job, when some workers may already
        be idle, are its shortest (longest-processing-time-first scheduling; at the Fig. 7 map
        of benchmarks/scaling.py a chunk at Omega = 0.8 takes 1.4 times one at 1.4, and run in
        task order one of two workers sat idle for the last 0.6 s of 5.6 s)."""
        cached = self.__dict__.get("_order_cache")
        if cached is None:
            chunks = sorted(range(self.n_chunks), key=lambda t: (-self.cost(t), t))
            first = {}
            for pos, c in enumerate(chunks):
                for k in self.checks_of(c):
                    first.setdefault(k, pos)
            checks = sorted(range(self.n_chunks, self.first_stage),
                            key=lambda t: (first.get(t, len(chunks)), -self.cost(t), t))
            # stage tasks in their own order: a kind numbers them after what they depend on
            cached = (*checks, *chunks, *range(self.first_stage, self.n_tasks))
            object.__setattr__(self, "_order_cache", cached)
        return cached

    @property
    def grid(self) -> tuple[int, ...]:
        """Number of chunks along each dimension."""
        return chunk_grid(self.shape, self.chunks)

    @property
    def n_chunks(self) -> int:
        return math.prod(self.grid)

    def block(self, index: int) -> dict[str, slice]:
        """Grid dimension → slice of chunk ``index`` (C order over :attr:`grid`)."""
        if not 0 <= index < self.n_chunks:
            raise IndexError(f"chunk {index} outside 0..{self.n_chunks - 1}")
        return dict(zip(self.dims, chunk_slices(self.shape, self.chunks, index)))

    def __iter__(self) -> Iterator[tuple[int, dict[str, slice]]]:
        for i in range(self.n_chunks):
            yield i, self.block(i)

    def chunk_sizes(self) -> dict[str, int]:
        return dict(zip(self.dims, self.chunks))


_PLANS: "OrderedDict[tuple[str, int | None], Plan]" = OrderedDict()


def plan(spec, chunk_points: int | None = None) -> Plan:
    """The plan of ``spec``: its kind's grid dimensions chunked by ``options.chunk_points``, and
    its check parts (check tasks of about ``chunk_points`` points each).

    Plans are cached per request: finding the check points hashes every point of the grid."""
    key = (spec.dumps(), chunk_points)
    cached = _PLANS.get(key)
    if cached is not None:
        _PLANS.move_to_end(key)
        return cached
    kind = spec.kind_obj
    grid: Mapping[str, int] = kind.grid_dims(spec)
    dims = tuple(grid)
    shape = tuple(grid.values())
    unsplit = tuple(d in kind.unsplit_dims(spec) for d in dims)
    points = chunk_points if chunk_points is not None else spec.options["chunk_points"]
    step_dim = kind.step_dim(spec)
    last = dims.index(step_dim) if step_dim in dims and len(dims) > 1 else None
    weights = {}
    if step_dim in dims:
        weights[step_dim] = steps_per_period(np.asarray(spec.axes[step_dim], dtype=float), spec.scan_options)
    if refined(spec):  # its level tasks read their chunk with a halo: square chunks (square_chunks says why)
        chunks = square_chunks(shape, points, (dims.index(step_dim), 2 * level_stride(spec, 0))
                               if step_dim in dims else None)
    else:
        chunks = choose_chunks(shape, points, unsplit, kind.align, last)
    cut = Plan(dims, shape, chunks, weights=weights)
    if pooled(spec):
        cut = Plan(dims, shape, cut.chunks, check_parts(spec, shape, points), weights)
    stages = tuple(kind.stage_tasks(spec, cut))
    if stages:
        cut = Plan(dims, shape, cut.chunks, cut.checks, weights, stages)
        for k, st in enumerate(stages):
            task = cut.first_stage + k
            if any(not 0 <= d < task for d in st.depends_on):
                raise ValueError(f"stage task {st.name} ({task}) depends on a task not before it: {st.depends_on}")
    _PLANS[key] = cut
    while len(_PLANS) > 32:
        _PLANS.popitem(last=False)
    return cut
