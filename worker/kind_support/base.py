"""What every scan kind shares: its options, axes rules, dataset layout and block computation.

A kind is a small object (one module each under :mod:`worker.kinds`) that answers:

* which axes it takes (how many, which names, the defaults),
* which options apply (a subset of :class:`rayduff_kernels.ScanOptions`, with kind-specific
  defaults, plus options of its own, usually a kernel function's keywords renamed),
* the dataset it produces (grid dimensions, trailing dimensions, variables, coordinates),
* how one block of the grid is computed with the kernels (:meth:`Kind.compute_block`),
* and, where it has them, inputs of its own beyond params, axes and options
  (:class:`KindInput`: a continuation's seeds), the finished jobs its inputs name
  (:meth:`Kind.check_references`, checked by the service at submission), and the overlays
  its plot draws over its own data (:attr:`Kind.overlay_kinds`).
* optionally, which variables decide where a 2-D map is refined (:attr:`Kind.refine_by`) and
  how any set of its points is computed (:meth:`Kind.compute_points`): such a kind offers the
  option ``refine`` (:mod:`worker.refinement`).

Options are :class:`rayduff_kernels.validation.Option` objects taken from the kernels
(``ScanOptions.option``, ``HB_OPTIONS``, ...): their bounds, defaults and descriptions are
stated there once, and :meth:`Option.check` is the one check every layer runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np

from rayduff_kernels.model import FIELD_NAMES, get_field
from rayduff_kernels.options import ScanOptions
from rayduff_kernels.validation import InputError, Option

from .. import refinement
from ..chunking import DEFAULT_CHUNK_MAX, DEFAULT_CHUNK_MIN, DEFAULT_CHUNK_SHARE
from ..lattice import Decider
from ..types import Block, ShouldStop, Spec, StageTask

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["Option", "Variable", "Kind", "KindInput", "OpenJob", "ShouldStop", "Decider", "scan_option",
           "axis_attrs", "CHUNK_OPTION", "FRESH_OPTION", "PRESENTATION_OPTIONS"]


def scan_option(name: str, default: Any = None) -> Option:
    """The ScanOptions field ``name`` as an :class:`Option` (optionally with another default)."""
    opt = ScanOptions.option(name)
    return opt if default is None else opt.renamed(name, default=default)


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


#: Opens a finished job's dataset for a kind whose inputs name jobs: (location of the
#: reference in the request, job id) → the lazy xarray Dataset; raises
#: :class:`InputError` at that location where there is no such successful job.
OpenJob = Callable[[tuple, str], Any]


@dataclass(frozen=True)
class KindInput:
    """An input of a kind's own, beside params, axes and options (a continuation's seeds).

    ``check(value, loc)`` returns the value normalised (plain JSON) or raises
    :class:`InputError` located inside ``loc`` (``("seeds", 1, "x")``); it is the one check of
    the input (the service adds none). ``schema`` is its JSON schema (for the OpenAPI document
    and the process description); ``required``: a request must give it, else it takes
    ``default``."""

    name: str
    title: str
    description: str
    schema: Mapping[str, Any]
    check: Callable[[Any, tuple], Any]
    required: bool = True
    default: Any = None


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
    #: Tangent vectors the kernels integrate for this kind (0, 1 or 2; simulate-based kinds).
    tangents: int = 0
    #: Inputs of the kind's own (beyond params, axes and options), in the order they are checked.
    inputs: tuple[KindInput, ...] = ()
    #: Whether ``compute_block`` reads other jobs' results (then it takes ``open_job``: job id →
    #: that job's lazy dataset, read from the same data root).
    reads_jobs: bool = False
    #: Kinds of the jobs whose results this kind's plot can draw over its own data.
    overlay_kinds: tuple[str, ...] = ()
    #: The variables whose agreement decides where a refined 2-D map is refined (option
    #: ``refine``, offered when this is not empty; :mod:`worker.refinement`). Adding one (an
    #: attractor id) is one more :class:`Decider`.
    refine_by: tuple[Decider, ...] = ()
    #: The value an inferred point of a refined map takes in each integer variable that does not
    #: decide refinement (a flag that only a computation can set, such as the half-step check).
    refine_inferred: Mapping[str, int] = {}
    #: Integer variables that an inferred point copies from its cell's lower corner although they
    #: differ between corners (any corner's value serves: which computed point's attractor a
    #: point shares, :mod:`worker.kind_support.job_attractors`).
    refine_from_corner: tuple[str, ...] = ()

    # ---------------------------------------------------------------- options
    def options(self) -> dict[str, Option]:
        """Every option a request may give, by name: the ScanOptions fields, then the kind's own."""
        cached = self.__dict__.get("_options")
        if cached is None:
            cached = {name: scan_option(name, default) for name, default in self.scan_options.items()}
            own = {opt.name for opt in self.extra_options}
            refine = refinement.REFINE_OPTIONS if self.refine_by else ()
            for opt in self.extra_options + refine + tuple(o for o in (CHUNK_OPTION, FRESH_OPTION) if o.name not in own):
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
                raise InputError(("options", name), f"unknown option for kind {self.name}; known are {known}",
                                 code="unknown_name")
        out = {name: opt.check(given[name], ("options", name)) if name in given else opt.default
               for name, opt in offered.items()}
        self.adjust_defaults(out, given)
        self.scan_options_for(out)  # cross-field checks of ScanOptions (e.g. samples <= periods)
        return out

    def adjust_defaults(self, resolved: dict[str, Any], given: Mapping[str, Any]) -> None:
        """Hook: change defaults that depend on other options (in place)."""

    def check_request(self, lengths: Mapping[str, int], options: Mapping[str, Any]) -> None:
        """Raise :class:`InputError` where the axes (name → number of points) and the resolved
        options do not go together (a refined map of one axis)."""
        if self.refine_by:
            refinement.check_request(lengths, options)

    def check_limit(self, lengths: Mapping[str, int], options: Mapping[str, Any], max_points: int) -> None:
        """Raise :class:`worker.types.LimitExceeded` where the job integrates more than
        ``max_points`` trajectories (a service's limit): nothing by default, the grid's points
        being checked already; a kind running several trajectories per grid point (the
        attractors kind: a set of initial conditions per parameter value) counts them here."""

    def scan_options_for(self, options: Mapping[str, Any]) -> ScanOptions:
        """The :class:`ScanOptions` the kernels get for these (resolved) options."""
        values = {name: options[name] for name in self.scan_options}
        values.update(self.fixed_scan_options)
        try:
            return ScanOptions.from_mapping(values)
        except InputError as exc:
            raise exc.within("options") from None

    # ---------------------------------------------------------------- inputs of its own, references
    def check_inputs(self, resolved: dict[str, Any], params: Mapping[str, float], options: Mapping[str, Any]) -> None:
        """Hook: checks across the kind's own inputs (``resolved``, normalised; may be changed in
        place), the fixed ``params`` and the resolved ``options`` (an :class:`InputError`)."""

    def check_references(self, spec: Spec, open_job: OpenJob) -> None:
        """Check the finished jobs ``spec``'s inputs name (none by default): ``open_job(loc,
        job_id)`` gives each one's dataset (or refuses it at ``loc``); raise
        :class:`InputError` at the offending input where a job does not suit. Run by the
        service at submission, where the ledger is."""

    def varied(self, spec: Spec) -> tuple[str, ...]:
        """The model inputs the job varies (its axes by default); the rest are its fixed
        parameters (:attr:`Spec.fixed`, the dataset's global attributes)."""
        return tuple(spec.axes)

    def attrs(self, spec: Spec) -> dict[str, Any]:
        """Global attributes of the kind's own for the dataset (none by default)."""
        return {}

    # ---------------------------------------------------------------- axes
    def check_axes(self, axes: Mapping[str, Any]) -> None:
        """Raise ``ValueError`` naming ``axes`` or ``axes.NAME`` when the axes do not suit the kind."""
        n = len(axes)
        if not (self.min_axes <= n <= self.max_axes):
            want = str(self.min_axes) if self.min_axes == self.max_axes else f"{self.min_axes} to {self.max_axes}"
            raise InputError(("axes",), f"kind {self.name} takes {want} axes, got {n}", code="out_of_range")
        for name in axes:
            try:
                get_field(name)
            except InputError:
                raise InputError(("axes", name), f"unknown parameter {name!r}; known are {', '.join(FIELD_NAMES)}",
                                 code="unknown_name") from None
            if name not in self.axis_names:
                raise InputError(("axes", name), f"not an axis of kind {self.name}; allowed are {', '.join(self.axis_names)}",
                                 code="not_allowed")

    # ---------------------------------------------------------------- dataset layout
    def grid_dims(self, spec: Spec) -> dict[str, int]:
        """The dimensions the job is planned (chunked) over, in order, with their lengths."""
        return {name: len(values) for name, values in spec.axes.items()}

    def unsplit_dims(self, spec: Spec) -> tuple[str, ...]:
        """Grid dimensions that must not be split across chunks (e.g. a sequential sweep)."""
        return ()

    def step_dim(self, spec: Spec) -> str | None:
        """The grid dimension whose values change the kernels' steps per period, if any
        (chunks are cut so that its points of one step count are whole lockstep blocks)."""
        return None

    def trailing_dims(self, spec: Spec) -> dict[str, int]:
        """Dimensions after the grid ones (sample, branch, time…), never chunked."""
        return {}

    def variables(self, spec: Spec) -> list[Variable]:
        raise NotImplementedError

    def coords(self, spec: Spec) -> dict[str, tuple[tuple[str, ...], np.ndarray, dict[str, Any]]]:
        """Coordinates: every axis as a dimension coordinate named after it."""
        return {name: ((name,), values, axis_attrs(name)) for name, values in spec.axes.items()}

    def compute_block(self, spec: Spec, block: Block, should_stop: ShouldStop, **kw):
        """Compute the variables over ``block`` (grid dim → slice); None if stopped (dismissed).

        Kinds with :attr:`resolution_check` take ``fine``: the lookup of the check tasks' outcomes."""
        raise NotImplementedError

    def compute_points(self, spec: Spec, indices: np.ndarray, should_stop: ShouldStop):
        """Compute every level variable (:meth:`level_variables`) but ``computed`` at the grid
        points ``indices`` (flat, C order over the grid), each a 1-D array in their order; None if
        stopped. Kinds that can refine (:attr:`refine_by`) compute a refined map's points with it.
        It may add, under :data:`worker.types.CHUNK_PART`, what the points found for a stage task
        (an attractor catalogue): the level task stores it as its part."""
        raise NotImplementedError(f"kind {self.name} computes no single points")

    def refine_deciders(self, spec: Spec) -> tuple[Decider, ...]:
        """The variables that decide where ``spec``'s refined map is refined: :attr:`refine_by`
        by default (a kind may add some for some maps: the attractor keys of a map over x0, v0)."""
        return tuple(self.refine_by)

    def refine_max_cell(self, spec: Spec) -> int | None:
        """The largest cell (grid steps a side) whose points ``spec``'s refined map infers where
        the request leaves option refine_max_cell at 0: None (no limit) by default; a kind may
        limit some maps (a basin over x0, v0)."""
        return None

    def level_variables(self, spec: Spec) -> list[Variable]:
        """The variables a refined map's level tasks compute and infer over the grid (every
        variable by default; not those a later stage task writes, such as attractor ids)."""
        return self.variables(spec)

    def compute_chunk(self, spec: Spec, block: Block, should_stop: ShouldStop, **kw):
        """What a chunk task computes over ``block``: :meth:`compute_block`, or for a refined
        map its coarse lattice only (:func:`worker.refinement.coarse_block`)."""
        if refinement.refined(spec):
            return refinement.coarse_block(self, spec, block, should_stop)
        return self.compute_block(spec, block, should_stop, **kw)

    def pools_check(self, spec: Spec) -> bool:
        """Whether the job's half-step check runs as check tasks over the whole grid
        (:mod:`worker.checks`). Not for a refined map: those would check points it never
        computes; it runs the kernels' own check on the points it computes instead."""
        return self.resolution_check and not refinement.refined(spec)

    # ---------------------------------------------------------------- stage tasks
    def stage_tasks(self, spec: Spec, plan) -> tuple[StageTask, ...]:
        """Tasks of the kind's own after the job's chunk and check tasks (``plan``: the job's
        :class:`~worker.planning.Plan` without them): a job-level merge of what the chunks
        found, levels of refinement. Each names the tasks it depends on (task numbers: chunks
        ``0 .. plan.n_chunks - 1``, checks next, then these in their order). By default the
        levels of a refined map (:func:`worker.refinement.level_tasks`; none for other jobs): a
        kind adding tasks of its own appends them to ``super().stage_tasks(spec, plan)``."""
        return refinement.level_tasks(spec, plan)

    def run_stage_task(self, spec: Spec, task: StageTask, store, should_stop: ShouldStop) -> int | None:
        """Run stage task ``task`` of a job whose store is ``store`` (a
        :class:`~worker.store.JobStore`), once the tasks it depends on are done: read what they
        wrote, write what it computes. Returns the points it computed (for its record), or None
        if stopped (the job was dismissed). By default a level of a refined map."""
        if refinement.is_level_task(task):
            return refinement.run_level(self, spec, task, store, should_stop)
        raise NotImplementedError(f"kind {self.name} declares no stage task {task.name!r}")

    # ---------------------------------------------------------------- the job's end
    def finished_attrs(self, spec: Spec, store) -> dict[str, Any]:
        """Attributes the job's store gains when it ends successfully, beside ``job_status``
        (:meth:`worker.store.JobStore.mark_finished`): by default what a refined map computed."""
        return refinement.finished_attrs(spec, store)

    # ---------------------------------------------------------------- presentation
    def plot(self, ds, overlay=None) -> "Figure":
        """The job's figure, drawn from its dataset ``ds`` alone (labels from its CF attributes),
        with ``overlay`` (another job's dataset, checked by :meth:`check_overlay`) drawn over it
        where the kind takes one.

        DESIGN CHOICE: matplotlib is imported only where a plot is drawn (the helpers of
        :mod:`worker.kind_support.plotting` import it lazily, so the kinds import those at the
        top), never at import, so a worker computing chunks or a client that only submits never
        loads it."""
        raise NotImplementedError(f"kind {self.name} draws no plot")

    def preview(self, spec: Spec, ds, level: int):
        """The dataset to plot while the job runs, once its progressive levels up to ``level``
        are done (:attr:`worker.planning.Plan.levels`), or None: by default a refined map on the
        lattice of that level (:func:`worker.refinement.level_view`)."""
        return refinement.level_view(spec, ds, level)

    def findings(self, ds, overlay=None) -> tuple[str, list[str]]:
        """What the job's dataset ``ds`` shows, in words (Markdown), and the statements where it
        disagrees with the paper (for the paper reproduction's index); with ``overlay``, also
        how the two compare, where the kind takes one."""
        return "", []

    def overlay_axes(self, ds) -> tuple[str, ...]:
        """The parameters along the plot's axes that an overlay must vary (its continued
        parameters, in any order; :func:`worker.kind_support.branches.check_overlay`); none by default."""
        return ()


def axis_attrs(name: str) -> dict[str, Any]:
    """CF attributes of a coordinate named after a model parameter."""
    f = get_field(name)
    return {"long_name": f.long_name, "units": f.unit, "description": f.description}
