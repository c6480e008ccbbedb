"""A refined 2-D map (option ``refine``): its options, its levels as tasks, and what each level reads and writes.

A kind offers refinement by naming the variables that decide it
(:attr:`worker.kind_support.base.Kind.refine_by`, :class:`~worker.lattice.Decider`) and computing any
set of points (:meth:`~worker.kind_support.base.Kind.compute_points`). A refined job then runs in
``refine_levels`` levels (:mod:`worker.lattice` says which points each level computes and
infers):

* level 0 is the job's chunk tasks, each computing only the coarse lattice points of its block
  (:func:`coarse_block`);
* level k >= 1 is one stage task per chunk (:func:`level_tasks`), run once the level k - 1
  tasks of its own and its neighbouring chunks are done: it reads their results from the store
  with a halo (:func:`~worker.lattice.window`), computes the points its non-uniform cells need,
  infers the points of its uniform cells, and writes its own chunk (:func:`run_level`).

Every point of the result is *computed* (exactly as ``rayduff_kernels.simulate`` computes it),
*inferred* from the uniform cell that holds it (floats, the exponents among them, interpolated
bilinearly from its corners; integer labels that decide refinement copied, they agree at every
corner; the kind's :attr:`~worker.kind_support.base.Kind.refine_inferred` values for its other
integers), or, while the job runs, not yet known: every variable then reads as its fill value.
The variable ``computed`` (CF flags) says which. A known point never changes again, so once
every task of levels 0..k is done the store holds a complete map on level k's lattice
(:func:`level_view`).

A kind may also return, for the points a task computes, a part for a later stage task
(:data:`~worker.types.CHUNK_PART` from :meth:`~worker.kind_support.base.Kind.compute_points`): the task
stores it as part :func:`part_index` (level x chunks + chunk) before its region. A map over x0,
v0 stores its computed points' attractor catalogue so, and its merge stage task, after the last
level, gives every point its attractor id (:mod:`worker.kind_support.job_attractors`).

DESIGN CHOICE: the zarr chunks stay the unit of the job's tasks. A level is a stage task per
chunk that writes only its own chunk, so no two tasks ever write one zarr chunk (each chunk is
written by its level-k task after its level-(k-1) task, never at once), the task count is known
when the job is planned (``refine_levels`` x chunks), and progress, resume and dismissal work as
for any job. A level starts chunk by chunk as soon as the cells it depends on are done, not
when the whole previous level is. The stage tasks are returned in level order, so a kind can
append tasks of its own after them (a job-level merge depending on the last level).
"""

from __future__ import annotations

import json
from typing import Any, Mapping, Protocol

import numpy as np

from rayduff_kernels.types import fill_value, flag_attrs
from rayduff_kernels.validation import InputError, Option

from .grid import flat_indices
from .lattice import Decider, LevelStep, lattice, on_lattice, point_levels, strides, uniform_cells, window
from .types import CHUNK_PART, Block, ShouldStop, Spec, StageTask

__all__ = ["REFINE", "REFINE_LEVELS", "REFINE_LLE_TOL", "REFINE_MAX_CELL", "REFINE_OPTIONS", "COMPUTED", "COMPUTED_ATTRS",
           "REFINE_CHECK", "REFINE_CHECK_ATTRS", "REFINE_CHECK_OPTION", "refined",
           "check_request", "default_chunk_points", "coarse_block", "level_tasks", "level_task", "is_level_task",
           "run_level", "finished_attrs", "level_view", "level_stride", "part_index", "RefinableKind"]


class RefinableKind(Protocol):
    """What the refinement needs of a kind: its name, marker variable and deciding variables,
    the variables of each level, how integers of inferred points are filled, and how any set of
    points is computed. :class:`worker.kind_support.base.Kind` is the implementation.

    DESIGN CHOICE: a Protocol here, in the lower module: the kinds' base imports this module (a
    kind's chunk, stage tasks and end attributes go through it), so naming the base's ``Kind``
    here would close a circle, even under ``TYPE_CHECKING``."""

    @property
    def name(self) -> str: ...
    @property
    def marker(self) -> str: ...
    @property
    def refine_inferred(self) -> Mapping[str, int]: ...
    @property
    def refine_from_corner(self) -> tuple[str, ...]: ...

    def level_variables(self, spec: Spec) -> list: ...

    def refine_deciders(self, spec: Spec) -> tuple[Decider, ...]: ...

    def refine_max_cell(self, spec: Spec) -> int | None: ...

    def compute_points(self, spec: Spec, indices: np.ndarray, should_stop: ShouldStop) -> Mapping[str, Any]: ...

REFINE = Option(
    "refine", "boolean", False,
    "refine a 2-D map adaptively: compute a coarse lattice first (every 2**(refine_levels-1)-th point along "
    "each axis), then, level by level, only the points of cells whose corners and neighbours differ in a "
    "deciding variable (regime, period, or the largest exponent by more than refine_lle_tol; over x0, v0 also "
    "the point's own cycle, within cycle_tol / 2, and wherever an aperiodic orbit is near), down to the "
    "requested resolution; the other points are inferred from the uniform cell that holds them, and the "
    "variable `computed` says which. Each level is written to the store as it completes",
)
REFINE_LEVELS = Option(
    "refine_levels", "integer", 4,
    "levels of a refined map (option refine): the coarse level takes every 2**(refine_levels-1)-th point "
    "along each axis (default 4: every 8th), each further level halves the spacing; every axis needs more "
    "points than that spacing",
    minimum=2, maximum=12,
)
REFINE_LLE_TOL = Option(
    "refine_lle_tol", "number", 0.01,
    "a refined map's cell is refined where the largest Lyapunov exponents of its corners and neighbours differ "
    "by more than this (1/time); by default the half-step check's own tolerance for exponents (check_lle_tol)",
    minimum=0.0, maximum=100.0,
)
REFINE_CHECK_OPTION = Option(
    "refine_check", "boolean", True,
    "a refined map's uniform cell is inferred only after its centre, computed, agrees with its corners; where it "
    "does not, every point of the cell is computed (variable refine_check; the job's refine_check_* attributes "
    "count them); false: cells are inferred from their corners and neighbours alone (fewer points computed)",
)
REFINE_MAX_CELL = Option(
    "refine_max_cell", "integer", 0,
    "the largest cell, in grid steps a side, whose points a refined map infers: a uniform cell of a coarser "
    "level is refined further all the same, so inferred points lie only in cells of at most this many steps; "
    "0 (the default): 2 for a map over x0 and v0 (a basin, whose boundaries are fractal as often as not), no "
    "limit for other maps",
    minimum=0, maximum=4096,
)
#: The options a kind that can refine offers (``Kind.refine_by`` not empty).
REFINE_OPTIONS = (REFINE, REFINE_LEVELS, REFINE_LLE_TOL, REFINE_CHECK_OPTION, REFINE_MAX_CELL)

#: The variable that says how each point of a refined map is known.
COMPUTED = "computed"
COMPUTED_ATTRS = {
    "long_name": "how the point is known (refined map)",
    **flag_attrs("inferred", "computed"),
    "comment": "computed: the kernels ran at this point; inferred: it lies in a uniform cell of the refinement "
               "(every corner and neighbour agree in the deciding variables) and takes the cell's values (its labels, "
               "equal at every corner, copied; floats interpolated bilinearly from the corners; a flag only a "
               "computation sets, such as `resolved`, at its not-checked value); missing "
               "(the fill value): not known yet, the job is still running",
}

#: The variable that says what the check sample of a refined map's uniform cells found.
REFINE_CHECK = "refine_check"
REFINE_CHECK_ATTRS = {
    "long_name": "check sample of the refinement: a uniform cell's centre computed before its points are inferred",
    "flag_values": [0, 1, 2], "flag_meanings": "not_a_check agreed disagreed",
    "comment": "agreed: the centre agrees with the cell's corners in every deciding variable, and the cell's other "
               "points are inferred; disagreed: it does not, and every point of the cell is computed instead",
}

#: Payload key of a level's stage tasks.
_LEVEL = "refine_level"


def refined(spec) -> bool:
    """Whether ``spec`` asks for a refined map of a kind that can refine."""
    return bool(spec.kind_obj.refine_by) and bool(spec.options.get(REFINE.name))


def check_request(lengths: Mapping[str, int], options: Mapping[str, Any]) -> None:
    """Refuse a refined request that cannot be refined: not two axes, or an axis no longer
    than the coarse level's spacing (:class:`InputError` at ``options.refine`` or ``options.refine_levels``)."""
    if not options.get(REFINE.name):
        return
    if len(lengths) != 2:
        raise InputError(("options", REFINE.name), f"refines maps over two axes; this request has {len(lengths)}",
                         code="out_of_range")
    spacing = strides(int(options[REFINE_LEVELS.name]))[0]
    for name, n in lengths.items():
        if n <= spacing:
            raise InputError(("options", REFINE_LEVELS.name),
                             f"the coarse level takes every {spacing}-th point, so every axis needs more than "
                             f"{spacing} points; axis {name} has {n} (fewer levels, or more points)",
                             code="out_of_range")


def default_chunk_points(options: Mapping[str, Any]) -> int:
    """A refined map's chunk size when the request gives none: 64 x S**2 points (S the coarse
    level's spacing: 4096 at the default 4 levels), so a chunk's coarse lattice is one lockstep
    block of the kernels (64 lanes).

    DESIGN CHOICE: a level task computes only the points its cells need, scattered, and the
    kernels run a partial block of 64 lanes at the cost of a whole one: with the unrefined
    default (at most 1024 points, 16 coarse points at S = 8) every level-0 task ran a block
    three quarters padding, and every level task paid ~65 ms of store reads and writes (its
    chunk and halo) for a handful of trajectories (the 257 x 257 map of tests/test_refinement.py:
    486 tasks, 35 s in one process)."""
    return 64 * strides(int(options[REFINE_LEVELS.name]))[0] ** 2


def level_stride(spec, level: int) -> int:
    """The lattice spacing of level ``level`` (0: the coarsest) of a refined ``spec``."""
    return strides(int(spec.options[REFINE_LEVELS.name]))[level]


# ---------------------------------------------------------------------- level 0: the chunk tasks
def _empty(kind: RefinableKind, spec, shape: tuple[int, ...]) -> dict[str, np.ndarray]:
    """Arrays of ``shape`` for every level variable of the kind, all at their fill value ("not known")."""
    return {v.name: np.full(shape, fill_value(v.dtype), dtype=v.dtype) for v in kind.level_variables(spec)}


def part_index(level: int, chunk: int, n_chunks: int) -> int:
    """The part (:meth:`worker.store.JobStore.write_part`) under which the level ``level`` task
    of chunk ``chunk`` stores what its computed points found: ``level * n_chunks + chunk`` (the
    chunk task's own number at level 0)."""
    return int(level) * int(n_chunks) + int(chunk)


def coarse_block(kind: RefinableKind, spec, block: Block, should_stop: ShouldStop) -> dict[str, np.ndarray] | None:
    """Level 0 over ``block``: the points of the coarse lattice computed, the others not known
    (with the points' part under :data:`~worker.types.CHUNK_PART` where the kind returns one)."""
    shape = spec.shape
    ranges = [np.arange(block[d].start, block[d].stop) for d in spec.axes]
    s = level_stride(spec, 0)
    mask = on_lattice(ranges[0], shape[0], s)[:, None] & on_lattice(ranges[1], shape[1], s)[None, :]
    out = _empty(kind, spec, mask.shape)
    part = _compute_into(kind, spec, block, mask, out, should_stop)
    if part is None:
        return None
    if part:
        out[CHUNK_PART] = part
    return out


def _compute_into(kind: RefinableKind, spec, block: Block, mask: np.ndarray, out: dict[str, np.ndarray],
                  should_stop: ShouldStop) -> dict[str, np.ndarray] | None:
    """Compute the points ``mask`` of ``block`` into the block's arrays ``out`` (marked computed).
    Returns None if stopped, else the part the kind returned for the points (empty where it
    returned none or no point was computed)."""
    if not mask.any():
        return {}
    idx = flat_indices(spec, block, spec.shape).reshape(mask.shape)[mask]
    values = kind.compute_points(spec, idx, should_stop)
    if values is None:
        return None
    part = values.pop(CHUNK_PART, {})
    for name, v in values.items():
        out[name][mask] = v
    out[COMPUTED][mask] = 1
    if REFINE_CHECK in out:
        out[REFINE_CHECK][mask] = 0
    return part


# ---------------------------------------------------------------------- levels 1..: stage tasks
def _ranges(block: Mapping[str, slice], dims) -> tuple[tuple[int, int], ...]:
    return tuple((int(block[d].start), int(block[d].stop)) for d in dims)


def level_task(plan, level: int, chunk: int) -> int:
    """The task number of chunk ``chunk``'s level ``level`` task in ``plan`` (level 0: its chunk
    task): the level tasks are the plan's first stage tasks, level by level, chunk by chunk
    (:func:`level_tasks`)."""
    return int(chunk) if level == 0 else plan.first_stage + (int(level) - 1) * plan.n_chunks + int(chunk)


def level_tasks(spec, plan) -> tuple[StageTask, ...]:
    """The stage tasks of a refined ``spec`` (none otherwise): for each level k >= 1 and chunk
    c, in that order, a task depending on the level k - 1 tasks (level 0: the chunk tasks) of
    every chunk its window reads. ``plan``: the job's plan without stage tasks."""
    if not refined(spec):
        return ()
    levels = int(spec.options[REFINE_LEVELS.name])
    dims, shape, n = plan.dims, plan.shape, plan.n_chunks
    blocks = [_ranges(plan.block(c), dims) for c in range(n)]
    out = []
    for k in range(1, levels):
        s = strides(levels)[k - 1]
        for c, ranges in enumerate(blocks):
            spans = [window(lo, hi, shape[i], s) for i, (lo, hi) in enumerate(ranges)]
            near = np.meshgrid(*[np.arange(w0 // plan.chunks[i], (w1 - 1) // plan.chunks[i] + 1)
                                 for i, (w0, w1) in enumerate(spans)], indexing="ij")
            chunks = np.ravel_multi_index([m.reshape(-1) for m in near], plan.grid)
            points = int(np.prod([hi - lo for lo, hi in ranges]))
            out.append(StageTask(
                f"refinement level {k} of chunk {c}", tuple(level_task(plan, k - 1, ch) for ch in sorted(chunks)),
                cost=points / 2 ** k, level=k,
                payload={_LEVEL: k, "block": {d: list(r) for d, r in zip(dims, ranges)},
                         "part": part_index(k, c, n)},
            ))
    return tuple(out)


def is_level_task(task: StageTask) -> bool:
    """Whether ``task`` is one of :func:`level_tasks`."""
    return _LEVEL in task.payload


def run_level(kind: RefinableKind, spec, task: StageTask, store, should_stop: ShouldStop) -> int | None:
    """Run a level's stage task: read its chunk and window, compute and infer, write its chunk.
    Returns the points it computed, or None if stopped (the job was dismissed)."""
    dims = tuple(spec.axes)
    level = int(task.payload[_LEVEL])
    target = tuple(tuple(task.payload["block"][d]) for d in dims)
    shape = spec.shape
    s = level_stride(spec, level - 1)
    span = tuple(window(lo, hi, shape[i], s) for i, (lo, hi) in enumerate(target))
    names = [v.name for v in kind.level_variables(spec)]
    win = store.read_region(names, tuple(slice(w0, w1) for w0, w1 in span))
    step = LevelStep(shape, target, s, span)
    lattice_values = {name: step.lattice_values(win[name]) for name in names}
    options = spec.options
    deciders = kind.refine_deciders(spec)
    tolerances = {d.variable: float(options[d.tolerance]) * d.scale if d.tolerance else 0.0 for d in deciders}
    uniform = uniform_cells({d.variable: lattice_values[d.variable] for d in deciders}, tolerances,
                            {d.variable: d.never for d in deciders if d.never})
    if s > max_cell(kind, spec):
        uniform[:] = False  # cells this large are refined further, uniform or not (option refine_max_cell)
    out = {name: step.target(win[name]) for name in names}
    unknown = out[COMPUTED] == fill_value("int8")
    compute, infer = step.decide(uniform, unknown)
    if not (compute.any() or infer.any()):
        return 0  # every point of the chunk known already (a uniform region): nothing to write
    block = {d: slice(lo, hi) for d, (lo, hi) in zip(dims, target)}
    none = np.zeros(infer.shape, dtype=bool)
    unknown_window = np.asarray(win[COMPUTED]) == fill_value("int8")
    checked = (_check_sample(kind, spec, step, block, deciders, tolerances, lattice_values, unknown_window, infer,
                             should_stop)
               if options.get(REFINE_CHECK_OPTION.name, True) else (none, none, none))
    if checked is None:
        return None
    agreed, disagreed, failed = checked
    failed |= agreed  # a check point in the chunk is stored as computed, agreed or not
    compute, infer = compute | failed, infer & ~failed
    part = _compute_into(kind, spec, block, compute, out, should_stop)
    if part is None:
        return None
    if infer.any():
        _infer(kind, spec, step, lattice_values, out, infer)
    if REFINE_CHECK in out:
        out[REFINE_CHECK][agreed] = 1
        out[REFINE_CHECK][disagreed] = 2
    if should_stop():
        return None
    if part:  # what the computed points found, for a later stage task: before the region
        store.write_part(int(task.payload["part"]), part)
    region = {name: tuple(slice(lo, hi) for lo, hi in target) for name in names}
    store.write_region(out, region, last=kind.marker)
    return int(compute.sum())


def max_cell(kind: RefinableKind, spec) -> float:
    """The largest cell (grid steps a side) whose points ``spec``'s refined map infers: option
    refine_max_cell, or where it is 0 the kind's default for the map (None: no limit, inf)."""
    given = int(spec.options.get(REFINE_MAX_CELL.name, 0))
    limit = given if given > 0 else kind.refine_max_cell(spec)
    return float("inf") if limit is None else float(limit)


def _check_sample(kind: RefinableKind, spec, step: LevelStep, block, deciders, tolerances, lattice_values,
                  unknown_window: np.ndarray, infer: np.ndarray, should_stop: ShouldStop):
    """Check before inferring: the centre of every uniform cell that holds points to infer is
    computed, and where it does not agree with the cell's corners in a deciding variable (within
    its tolerance; a missing value only with missing; a value that never makes a cell uniform)
    the cell is not uniform after all: every point in or on it is computed (``unknown_window``:
    the window's points not known yet; a cell whose centre is known was decided before). Returns (agreed,
    disagreed, failed) masks over the target: the centres inside it that agreed and did not, and
    the points to compute instead of inferring; None if stopped.

    DESIGN CHOICE: a cell's check is its centre point, computed here whether or not it lies in
    this chunk (a cell on a chunk's edge is decided alike by both chunks: a point's result depends
    on its inputs alone), into a scratch result, and computed again as a stored point (flagged
    computed) by the chunk that holds it, so a level's part (a basin's catalogue of its computed
    points) comes from one computation. It costs one point per uniform cell, computed twice (6 %
    more points on tests/test_refinement.py's disc), against a map whose inferred labels were
    wrong at 10 % of the points of a fractal basin (issue 25)."""
    none = np.zeros(infer.shape, dtype=bool)
    ci, cj = np.nonzero(step.cells_of(infer))
    ga, gb, inside = step.cell_centres(ci, cj)
    # a centre known already was decided with its cell at an earlier level (a uniform region there)
    inside &= unknown_window[ga - step.start[0], gb - step.start[1]]
    ci, cj, ga, gb = ci[inside], cj[inside], ga[inside], gb[inside]
    if ci.size == 0:
        return none, none, none
    values = kind.compute_points(spec, np.ravel_multi_index((ga, gb), spec.shape).astype(np.int64), should_stop)
    if values is None:
        return None
    bad = np.zeros(ci.size, dtype=bool)
    for d in deciders:
        got = np.asarray(values[d.variable], dtype=np.float64)
        v = np.asarray(lattice_values[d.variable], dtype=np.float64)
        corners = np.stack([v[ci, cj], v[ci + 1, cj], v[ci, cj + 1], v[ci + 1, cj + 1]], axis=1)  # (m, 4)
        missing = np.isnan(corners)
        apart = np.abs(np.where(missing, 0.0, corners) - got[:, None]) > tolerances.get(d.variable, 0.0)
        bad |= np.where(np.isnan(got)[:, None], ~missing, missing | apart).any(axis=1)
        if d.never:
            bad |= np.isin(got, d.never)
    failed_cells = np.zeros((step.a.lattice.size - 1, step.b.lattice.size - 1), dtype=bool)
    failed_cells[ci[bad], cj[bad]] = True
    agreed, disagreed = step.at_grid(ga[~bad], gb[~bad]), step.at_grid(ga[bad], gb[bad])
    return agreed, disagreed, infer & step.in_cells(failed_cells)


def _infer(kind: RefinableKind, spec, step: LevelStep, lattice_values, out, where) -> None:
    """Fill the points ``where`` from their uniform cells: floats interpolated, integer deciding
    variables copied (equal at every corner), the kind's fixed values for its other integers, and
    its :attr:`~worker.kind_support.base.Kind.refine_from_corner` integers copied from the lower corner."""
    deciders = {d.variable for d in kind.refine_deciders(spec)}
    for var in kind.level_variables(spec):
        name = var.name
        if name in (COMPUTED, REFINE_CHECK):
            out[name][where] = 0
        elif name in kind.refine_inferred:
            out[name][where] = kind.refine_inferred[name]
        elif np.dtype(var.dtype).kind == "f":  # deciding within a tolerance (the exponent) or not
            out[name][where] = step.interpolate(lattice_values[name], where)
        elif name in deciders or name in kind.refine_from_corner:  # equal at every corner, or any serves
            out[name][where] = step.corner(lattice_values[name], where)
        else:
            raise ValueError(f"kind {kind.name}: variable {name} is an integer neither deciding refinement nor "
                             "given a value for inferred points (Kind.refine_inferred)")


# ---------------------------------------------------------------------- the job's end, its views
def finished_attrs(spec, store) -> dict[str, Any]:
    """The attributes a refined job's store gains at its end (none for other jobs): how many
    trajectories were computed and inferred, in all and per level, as counts and as the
    fraction of the full grid."""
    if not refined(spec):
        return {}
    levels = int(spec.options[REFINE_LEVELS.name])
    flags = np.asarray(store.open_group("r")[COMPUTED][...])
    shape = flags.shape
    level = np.maximum(point_levels(shape[0], levels)[:, None], point_levels(shape[1], levels)[None, :])
    total = int(np.prod(shape))
    computed = flags == 1
    per_level = [int(np.sum(computed & (level == k))) for k in range(levels)]
    check = {}
    if REFINE_CHECK in store.open_group("r"):
        c = np.asarray(store.open_group("r")[REFINE_CHECK][...])
        n_checks, n_bad = int(np.sum((c == 1) | (c == 2))), int(np.sum(c == 2))
        check = {"refine_check_points": n_checks, "refine_check_disagreed": n_bad,
                 "refine_check_disagreement": n_bad / n_checks if n_checks else 0.0}
    return {
        **check,
        "refine_inferred_fraction": float(np.sum(flags == 0)) / total,
        "refine_grid_points": total,
        "refine_computed_points": int(computed.sum()),
        "refine_inferred_points": int(np.sum(flags == 0)),
        "refine_computed_fraction": float(computed.sum()) / total,
        "refine_computed_by_level": json.dumps(per_level),
        "refine_levels": levels,
    }


def level_view(spec, ds, level: int):
    """The dataset ``ds`` of a refined job on the lattice of its ``level``-th level (1: the
    coarse one), which every task of levels up to it has made whole; None for other jobs."""
    if not refined(spec):
        return None
    levels = int(spec.options[REFINE_LEVELS.name])
    if not 1 <= level <= levels:
        raise ValueError(f"level: must be 1 .. {levels}, got {level}")
    s = level_stride(spec, level - 1)
    view = ds.isel({d: lattice(n, s) for d, n in zip(spec.axes, spec.shape)})
    view.attrs["level_note"] = (f"level {level} of {levels}: every {s}-th point of the final grid, still running"
                                if level < levels else f"level {level} of {levels}")
    return view
