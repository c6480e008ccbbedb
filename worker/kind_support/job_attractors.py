"""A job's attractors: each chunk's catalogue, the job-level merge giving global ids, the catalogue and metrics stored.

Maps over the initial conditions (x0, v0) (the basin kind; a lyapunov map over x0 and v0)
label every point by the attractor it reaches (issue 15, items 3 to 5):

* each chunk task runs its points, and by default each point's final-state sensitivity twin
  (option ``sensitivity``; the twin is the kernels' ``twin`` option, an offset of
  ``twin_offset`` in x0 and v0 by default), identifies the attractors of its points and twins
  together (:func:`rayduff_kernels.attractors.identify`) and stores its catalogue and local ids
  beside the chunk (:meth:`worker.store.JobStore.write_part`);
* one stage task, once every chunk is done, merges the catalogues
  (:func:`rayduff_kernels.attractors.merge`: global ids in canonical order, periodic attractors
  by period then smallest occupied cell, aperiodic ones last; the result depends only on the
  union of the job's trajectories, never on the chunking, the workers or a rerun), relabels the
  local ids, and writes the per-point ``attractor`` and ``sensitive`` variables, the catalogue
  along the ``attractor_id`` dimension (its coordinate: the ids ``attractor`` holds) and the basin
  metrics (:func:`variables` lists them all).

Until that stage task is done the variables it writes read as missing (their fill value), while
the chunks' own variables (``regime`` ...) are already there.

A refined map (option ``refine``, :mod:`worker.refinement`; issue 17 item 1) labels its points too:

* each computed point carries a key of its own cycle, independent of the chunk (``cycle_x``,
  ``cycle_v``: its canonical cycle's first point, the one the catalogue's canonical order reads),
  and the keys decide refinement beside regime, period and exponent (:func:`deciders` says why an
  inferred point's attractor is then its corners'); a stencil holding an aperiodic orbit is
  never uniform, as no single point's key names an aperiodic attractor;
* every level task (level 0: the chunk task) runs its computed points with their twins and stores
  their catalogue part (with their flat indices) under part ``level * n_chunks + chunk``;
* the merge stage task runs after the last level: the computed points get their global ids, each
  inferred point the id of the computed point named in its ``attractor_source`` (a corner of its
  uniform cell, or that corner's source);
* sensitivity twins run for computed points only: inferred points read ``sensitive`` not_checked;
  twins do not decide refinement (their flag compares global ids, which only the merge has).
  Counts, fractions, escaped and unsettled shares, basin entropies and the grid pairs are of every
  point; the catalogue's kinds, cycles and mean exponents, the robust fractions, the sensitive share
  and the twins' pair set of the computed points alone. Each variable says which in its ``points``
  attribute.

The uncertainty exponent (Grebogi et al. 1983) is fitted to the fraction f(eps) of pairs of
points whose outcomes differ (:func:`rayduff_kernels.basin_metrics.uncertainty_exponent`), from
the same runs: each point and its offset twin (eps = twin_offset * sqrt(2), direction (1, 1)),
and pairs of grid points k = 1, 2, 4, ... steps apart along the grid's diagonal (eps = k times
the diagonal of one grid cell; the axes' mean spacing where a grid is not uniform).
DESIGN CHOICE: grid pairs rather than more trajectories: one offset gives one eps, the fit needs
two decades, and the grid's points are already computed. Pairs overlap (a point is in several),
so the binomial weights overstate the information; the fit's standard error is inflated by its
chi^2 where the points scatter more than binomially. Where fewer than three separations have
0 < f < 1 over two decades (a smooth boundary on a coarse grid: no twin differs) the exponent
is NaN.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

import rayduff_kernels as rk
from rayduff_kernels.scan import tail_length
from rayduff_kernels.types import APERIODIC_REGIMES, REGIME_FLAGS, SENSITIVE_FLAGS, fill_value
from rayduff_kernels.validation import Option

from ..chunking import chunk_grid, chunk_slices
from ..lattice import Decider
from ..refinement import COMPUTED, REFINE_LEVELS, level_task, part_index, refined
from ..types import CHUNK_PART, ShouldStop, StageTask

__all__ = ["SENSITIVITY", "MAX_ATTRACTORS", "ENTROPY_BOX", "OPTIONS", "MERGE_TASK", "ATTRACTOR", "ATTRACTOR_DIM",
           "SENSITIVE", "SOURCE", "TWIN_DIFFERS", "MAX_INFERRED_CELL", "CYCLE_X", "CYCLE_V", "labels_attractors",
           "twin_keys", "twin_key",
           "trailing_dims", "variables", "point_variables", "deciders", "coords", "chunk_part",
           "points_values", "merge_task", "run_merge", "separations"]

SENSITIVITY = Option(
    "sensitivity", "boolean", True,
    "maps over x0 and v0: every point also runs its final-state sensitivity twin (option twin: by default "
    "the initial state moved by twin_offset in x0 and v0) and is flagged `sensitive` where the twin reaches "
    "another attractor or escapes; false: no twins (half the work), `sensitive` reads not_checked",
)
MAX_ATTRACTORS = Option(
    "max_attractors", "integer", 32,
    "maps over x0 and v0: length of the `attractor` dimension of the catalogue (attractors beyond it, in "
    "canonical order, keep their ids but no catalogue entry; `attractors_found` says how many there are)",
    minimum=1, maximum=4096,
)
#: The options of a kind that labels attractors.
OPTIONS = (SENSITIVITY, MAX_ATTRACTORS)

#: Box side (grid points) of the basin entropy (Daza et al. 2016 use 5 x 5).
ENTROPY_BOX = 5

#: The stage task's name.
MERGE_TASK = "attractors"
ATTRACTOR = "attractor"
#: The catalogue's dimension: its coordinate is the id that ``attractor`` holds.
#: DESIGN CHOICE: not ``attractor``: xarray makes a variable named like a dimension a coordinate
#: (a 2-D one here), so the per-point ids would leave the data variables.
ATTRACTOR_DIM = "attractor_id"
SENSITIVE = "sensitive"
#: A refined map's per-point key of its own cycle (decides refinement): the cycle's
#: lexicographically smallest strobe point, as the catalogue's canonical order reads it.
CYCLE_X, CYCLE_V = "cycle_x", "cycle_v"
#: A refined map: the flat index of the computed point whose attractor a point shares.
SOURCE = "attractor_source"
#: A refined map's per-point preview of ``sensitive`` that its levels can read (decides refinement):
#: whether a twin reached another attractor of the chunk's own catalogue, or escaped.
TWIN_DIFFERS = "twin_differs"
#: The largest cell (grid steps a side) a refined map over x0, v0 infers by default (option
#: refine_max_cell 0).
#: DESIGN CHOICE: 2, not the coarse lattice's 8. A basin's boundary is fractal as often as not, with
#: islands of one attractor's basin inside another's below any lattice's spacing; what a cell's
#: corners, neighbours and centre do not sample, inference gets wrong. On Fig. 15's basin (512 x
#: 512, benchmarks/refine.py) cells of up to 8 steps gave 956 of 10959 inferred labels wrong
#: (8.7 %) with the centre check, 95.8 % of the points computed; cells of 2 steps with the twins'
#: verdict deciding too (:data:`TWIN_DIFFERS`) gave 6 of 3347 (0.18 %), 98.7 % computed. A smooth basin pays more (every other point computed at least), which the
#: option refine_max_cell undoes where a researcher knows the boundary is smooth.
MAX_INFERRED_CELL = 2
#: Simulate's outputs the identification needs (beside the stored variables).
_IDENTIFY_KEYS = ("regime", "period", "tail", "cycle", "lle", "lle2")
_CAT = "cat_"

_AXES = frozenset({"x0", "v0"})


def labels_attractors(spec) -> bool:
    """Whether ``spec``'s points get attractor ids: a map over x0 and v0, refined or not (a
    refined map's inferred points take the id of their uniform cell's points)."""
    return set(spec.axes) == _AXES


def deciders(spec, base: tuple[Decider, ...]) -> tuple[Decider, ...]:
    """What decides a refined map over x0, v0: the kind's ``base`` deciders (regime, period,
    exponent), with every stencil holding an aperiodic regime refined, and the point's cycle
    key (:data:`CYCLE_X`, :data:`CYCLE_V`) within half of ``cycle_tol``.

    Why this makes inferred ids right: a cell is uniform only where all 16 points of its stencil
    are escaped, or all unsettled, or all periodic of one period with their canonical cycle
    points within cycle_tol / 2 of each other in x and in v. Such points' cycle points lie in the
    same or neighbouring cells of side cycle_tol, which :func:`rayduff_kernels.attractors.merge`
    always joins: they reach one attractor, whatever the other points of the job. (Half, not the
    whole tolerance: at exactly cycle_tol apart the quotients' rounding could put the cells two
    apart.) An aperiodic orbit's attractor is a connected component of many orbits' occupied
    cells, which no single point's key can name independently of the chunking (two points on one
    chaotic attractor occupy different cells): a cell with one in its stencil is refined down to
    the requested resolution, so every aperiodic point is computed."""
    out = tuple(replace(d, never=tuple(d.never) + APERIODIC_REGIMES) if d.variable == "regime" else d for d in base)
    out += (Decider(CYCLE_X, "cycle_tol", 0.5), Decider(CYCLE_V, "cycle_tol", 0.5))
    # a stencil holding a point whose twin went elsewhere is at a boundary finer than the grid
    return out + ((Decider(TWIN_DIFFERS, never=(1.0,)),) if twin_keys(spec) else ())


def point_variables(spec) -> list[tuple[str, tuple[str, ...], str, dict]]:
    """What a refined map's level tasks write beside the kind's per-point variables (none for a
    map not refined): each point's cycle key and the computed point whose attractor it shares."""
    if not refined(spec):
        return []
    grid = tuple(spec.axes)
    key = ("the key of the point's own periodic orbit, which decides refinement: its lexicographically smallest "
           "strobe point (NaN unless periodic; inferred points: interpolated from their cell's corners, which "
           "agree within cycle_tol / 2)")
    twins = [(TWIN_DIFFERS, grid, "int8", {
        "long_name": "whether a sensitivity twin of the point reached another attractor than the point (by the "
                     "catalogue of the points computed with it) or escaped: what sensitive will say, known to the "
                     "levels, which refine every cell whose stencil holds one",
        "flag_values": [-1, 0, 1], "flag_meanings": "not_checked same differs"})] if twin_keys(spec) else []
    return twins + [
        (CYCLE_X, grid, "float64", {"long_name": "cycle key x(nT) " + key, "units": "1"}),
        (CYCLE_V, grid, "float64", {"long_name": "cycle key x'(nT)", "units": "1"}),
        (SOURCE, grid, "int64", {"long_name": "the computed point whose attractor this point shares (flat index, C "
                                              "order over the grid): itself where computed, a corner of its "
                                              "uniform cell (or that corner's own) where inferred", "units": "1"}),
    ]


def twin_keys(spec) -> tuple[str, ...]:
    """The twins' outputs a chunk keeps (none with ``sensitivity`` off)."""
    return _IDENTIFY_KEYS if spec.options.get(SENSITIVITY.name, True) else ()


def separations(spec) -> np.ndarray:
    """The grid separations k (diagonal steps) of the uncertainty pairs: 1, 2, 4, ... up to half
    the shorter axis."""
    n = min(len(v) for v in spec.axes.values())
    ks, k = [], 1
    while 2 * k <= n:
        ks.append(k)
        k *= 2
    return np.asarray(ks, dtype=np.int64)


def trailing_dims(spec) -> dict[str, int]:
    return {ATTRACTOR_DIM: int(spec.options[MAX_ATTRACTORS.name]), "attractor_point": tail_length(spec.scan_options),
            "separation": 1 + separations(spec).size}


def coords(spec) -> dict[str, tuple]:
    n = int(spec.options[MAX_ATTRACTORS.name])
    return {ATTRACTOR_DIM: ((ATTRACTOR_DIM,), np.arange(n, dtype=np.int32),
                        {"long_name": "attractor id (canonical order: periodic by period, then position; "
                                      "aperiodic last)", "units": "1"}),
            "separation": (("separation",), np.arange(1 + separations(spec).size, dtype=np.int32),
                           {"long_name": "uncertainty pair set: 0 the points and their offset twins, then grid "
                                         "pairs k = 1, 2, 4, ... diagonal steps apart", "units": "1"})}


def twin_key(i: int, key: str) -> str:
    """The name under which output ``key`` of a point's ``i``-th sensitivity twin is returned."""
    return f"twin{i}_{key}"


def variables(spec) -> list[tuple[str, tuple[str, ...], str, dict]]:
    """What the merge stage task writes (the chunks write none of it): (name, dims, dtype, attrs)
    of each variable, for :class:`worker.kind_support.base.Variable`."""
    grid = tuple(spec.axes)
    cat = (ATTRACTOR_DIM,)
    one = {"units": "1"}

    def f(name, dims, long_name, dtype="float64", **attrs):
        return (name, dims, dtype, {"long_name": long_name, **one, **attrs})

    frac = "share of the grid's points reaching it, with its binomial standard error sqrt(f (1 - f) / n)"
    robust = "among the points not flagged sensitive (their outcome looked robust under the twin)"
    out = [
        f(ATTRACTOR, grid, "attractor reached (catalogue index; -1 escaped, -2 unsettled)", "int32",
          comment="written by the job's merge stage once every chunk is done: ids agree across chunks, "
                  "workers and reruns"),
        (SENSITIVE, grid, "int8", {"long_name": "final-state sensitivity: the twin reached another outcome",
                                   **SENSITIVE_FLAGS}),
        ("attractor_kind", cat, "int8", {"long_name": "attractor kind (periodic, or the most common regime of an "
                                                      "aperiodic attractor's points)", **REGIME_FLAGS}),
        f("attractor_period", cat, "period in forcing periods (0 aperiodic)", "int16"),
        f("attractor_x", cat + ("attractor_point",), "representative strobe points x(nT) (a cycle, its "
          "lexicographically smallest point first; an aperiodic attractor's last strobe points; NaN padded)"),
        f("attractor_v", cat + ("attractor_point",), "representative strobe points x'(nT)"),
        f("attractor_lle", cat, "mean largest Lyapunov exponent of its points"),
        f("attractor_lle2", cat, "mean second Lyapunov exponent of its points"),
        f("attractor_count", cat, "grid points reaching it", "int64"),
        f("attractor_fraction", cat, "basin fraction: " + frac),
        f("attractor_fraction_stderr", cat, "standard error of the basin fraction"),
        f("attractor_fraction_robust", cat, "basin fraction " + robust),
        f("attractor_fraction_robust_stderr", cat, "standard error of the robust basin fraction"),
        f("attractors_found", (), "attractors found (the catalogue holds at most max_attractors)", "int32"),
        f("attractor_lim", cat, "local integrity measure LIM (Soliman & Thompson 1989): radius of the largest "
          "disc centred on the attractor's strobe points that lies in its basin (x, v units; the smallest over "
          "a cycle's points; its global integrity measure, the basin's area share, is attractor_fraction)",
          uncertainty="integrity_resolution"),
        f("attractor_integrity_factor", cat, "integrity factor IF (Lenci & Rega 2003): radius of the largest "
          "disc anywhere in its basin, the window's edge a boundary (x, v units)", uncertainty="integrity_resolution"),
        f("integrity_resolution", (), "uncertainty of attractor_lim and attractor_integrity_factor: the grid step "
          "(x, v units)"),
    ]
    for name, what in (("escaped", "escaping"), ("unsettled", "unsettled at max_transient_periods")):
        out += [f(f"{name}_fraction", (), f"share of the points {what}"),
                f(f"{name}_fraction_stderr", (), f"standard error of the {name} share"),
                f(f"{name}_fraction_robust", (), f"share of the points {what}, " + robust),
                f(f"{name}_fraction_robust_stderr", (), f"standard error of the robust {name} share")]
    out += [
        f("sensitive_fraction", (), "share of the points flagged sensitive"),
        f("sensitive_fraction_stderr", (), "standard error of the sensitive share"),
        f("basin_entropy", (), f"basin entropy S_b (Daza et al. 2016; boxes of {ENTROPY_BOX} x {ENTROPY_BOX} "
          "points, natural log; escape and unsettled are outcomes)"),
        f("boundary_basin_entropy", (), "boundary basin entropy S_bb (mean over boxes holding more than one "
          "outcome; above ln 2 proves a fractal boundary)"),
        f("uncertainty_exponent", (), "uncertainty exponent alpha (Grebogi et al. 1983): f(eps) ~ eps^alpha, "
          "fitted over the separations (method fit); 1 where the twins' set bounds it from below by 0.8 or more "
          "without a differing pair (method smooth); NaN where fewer than 3 sets over two decades have 0 < f < 1 "
          "(method none)"),
        f("uncertainty_exponent_stderr", (), "standard error of the uncertainty exponent: a bootstrap over square "
          "tiles of the grid with a jackknife over the separations (overlapping pairs are not independent); "
          "method smooth: half the interval from the lower bound to 1"),
        f("uncertainty_exponent_u95", (), "expanded uncertainty of the uncertainty exponent: twice its standard "
          "error, so alpha +- this is an interval of about 95 % (the standard error alone covers about 68 %)"),
        ("uncertainty_exponent_method", (), "int8", {"long_name": "how the uncertainty exponent was found",
                                                     "flag_values": np.arange(len(rk.UNCERTAINTY_METHODS), dtype=np.int8),
                                                     "flag_meanings": " ".join(rk.UNCERTAINTY_METHODS)}),
        f("uncertainty_exponent_lower_bound", (), "method smooth: the lower bound on alpha from the twins' set "
          "with no differing pair (at most 3/n differ, 95 %) against the grid's smallest separation that has one"),
        f("uncertainty_eps", ("separation",), "distance eps of each pair set (x, v units)"),
        f("uncertainty_pairs", ("separation",), "pairs in each set", "int64"),
        f("uncertainty_differ", ("separation",), "pairs whose two outcomes differ", "int64"),
    ]
    return _say_points(spec, out)


#: A refined map's variables by the points they are of (the rest: every point of the grid,
#: computed and inferred: counts, fractions, escaped and unsettled shares, basin entropies).
_COMPUTED_ONLY = frozenset({"attractor_fraction_robust", "attractor_fraction_robust_stderr", "escaped_fraction_robust",
                            "escaped_fraction_robust_stderr", "unsettled_fraction_robust",
                            "unsettled_fraction_robust_stderr", "sensitive_fraction", "sensitive_fraction_stderr"})
_IDENTIFIED = frozenset({"attractor_kind", "attractor_period", "attractor_x", "attractor_v", "attractor_lle",
                         "attractor_lle2", "attractors_found"})
_PAIRS = frozenset({"uncertainty_eps", "uncertainty_pairs", "uncertainty_differ", "uncertainty_exponent",
                    "uncertainty_exponent_stderr", "uncertainty_exponent_u95", "uncertainty_exponent_method",
                    "uncertainty_exponent_lower_bound"})
_POINTS = {
    ATTRACTOR: "every point: a computed point's own attractor; an inferred point's, that of its uniform cell's "
               "points (attractor_source names one)",
    SENSITIVE: "computed points (inferred points read not_checked: they have no twin)",
    **{name: "computed points only (inferred points have no twin)" for name in _COMPUTED_ONLY},
    **{name: "identified from the computed points and their twins (inferred points have no trajectory)"
       for name in _IDENTIFIED},
    **{name: "set 0: the computed points and their twins; the grid pairs: every point, computed and inferred"
       for name in _PAIRS},
}


def _say_points(spec, out):
    """A refined map's variables say which points they are of (an attribute ``points``)."""
    if not refined(spec):
        return out
    every = "every point of the grid, computed and inferred"
    return [(name, dims, dtype, {**attrs, "points": _POINTS.get(name, every)}) for name, dims, dtype, attrs in out]


def chunk_part(spec, data: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A chunk's attractors from its simulate outputs ``data`` (the points' keys and their twins'
    under ``twin{i}_key``): local ids of points and twins (flat, C order over the block) and the
    block's catalogue (``cat_`` + :data:`rayduff_kernels.attractors.CATALOGUE_KEYS`)."""
    opts = spec.scan_options
    results = [{k: data[k] for k in _IDENTIFY_KEYS}]
    i = 0
    while twin_key(i, "regime") in data:
        results.append({k: data[twin_key(i, k)] for k in _IDENTIFY_KEYS})
        i += 1
    ids, cat = rk.identify(results, opts, counted=[True] + [False] * (len(results) - 1))
    part = {"ids": ids[0].ravel().astype(np.int64)}
    part.update({f"twin{j}_ids": t.ravel().astype(np.int64) for j, t in enumerate(ids[1:])})
    part.update({_CAT + k: v for k, v in cat.items()})
    return part


def points_values(spec, data: dict[str, np.ndarray], indices: np.ndarray) -> dict[str, np.ndarray]:
    """A refined map's computed points (``data``: simulate's outputs at the flat grid points
    ``indices``, 1-D in their order, with their twins'): their cycle keys, their own index as
    the point whose attractor they share, and their part (:func:`chunk_part` plus ``index``)."""
    first = rk.periodic_cycles(data["regime"], data["period"], data["tail"], data["cycle"])[:, 0]
    part = chunk_part(spec, data)
    part["index"] = np.asarray(indices, dtype=np.int64)
    out = {CYCLE_X: first[:, 0], CYCLE_V: first[:, 1], SOURCE: np.asarray(indices, dtype=np.int64), CHUNK_PART: part}
    twins = [part[k] for k in part if k.startswith("twin") and k.endswith("_ids")]
    if twins:
        out[TWIN_DIFFERS] = np.any([t != part["ids"] for t in twins], axis=0).astype(np.int8)
    return out


def merge_task(spec, plan) -> StageTask:
    """The job-level merge: after every chunk task (a refined map: after its last level); its
    payload, the grid and its chunk lengths (a refined map: the number of level parts)."""
    payload = {"shape": list(plan.shape), "chunks": list(plan.chunks)}
    depends = tuple(range(plan.n_chunks))
    if refined(spec):
        levels = int(spec.options[REFINE_LEVELS.name])
        depends = tuple(level_task(plan, levels - 1, c) for c in range(plan.n_chunks))
        payload["parts"] = part_index(levels, 0, plan.n_chunks)
    return StageTask(MERGE_TASK, depends_on=depends, cost=0.01 * math.prod(plan.shape), payload=payload)


def _offset_twin(spec) -> int | None:
    """Which twin is the offset one (None for half_step twins only)."""
    kinds = rk.twin_kinds(spec.scan_options.twin)
    return kinds.index("offset") if "offset" in kinds else None


def run_merge(spec, task: StageTask, store, should_stop: ShouldStop) -> int | None:
    """Read every chunk's part, merge, write the per-point ids and flags, the catalogue and the
    metrics. Returns the grid's points, or None if stopped."""
    shape = tuple(task.payload["shape"])
    got = _refined_ids(spec, task, store, should_stop) if refined(spec) else _chunk_ids(task, store, should_stop)
    if got is None:
        return None
    merged, ids, twins, checked = got
    sensitive = np.full(shape, -1, dtype=np.int8)
    if twins:
        sensitive[checked] = rk.sensitivity_flags(ids[checked], *(t[checked] for t in twins))
    values = _catalogue_values(spec, merged, ids, sensitive if twins else None, checked)
    values.update(_metrics(spec, ids, twins, checked))
    if should_stop():
        return None
    values[SENSITIVE] = sensitive
    values[ATTRACTOR] = ids.astype(np.int32)
    store.write_whole(values, last=ATTRACTOR)  # last: where it is present, the catalogue is written
    return int(ids.size)


def _merged(parts):
    cats = [{k[len(_CAT):]: v for k, v in p.items() if k.startswith(_CAT)} for p in parts]
    return rk.merge(cats)


def _chunk_ids(task, store, should_stop):
    """A map not refined: every chunk's part (one per chunk task), merged; (catalogue, ids,
    twins' ids, the points checked: all)."""
    shape = tuple(task.payload["shape"])
    chunks = tuple(task.payload["chunks"])
    blocks = [chunk_slices(shape, chunks, c) for c in range(math.prod(chunk_grid(shape, chunks)))]
    parts = []
    for c in range(len(blocks)):
        if should_stop():
            return None
        parts.append(store.read_part(c))
    merged, maps = _merged(parts)
    ids = np.empty(shape, dtype=np.int64)
    twins = [np.empty(shape, dtype=np.int64) for k in parts[0] if k.startswith("twin")]
    for sel, p, m in zip(blocks, parts, maps):
        bshape = tuple(s.stop - s.start for s in sel)
        ids[sel] = rk.relabel(p["ids"], m).reshape(bshape)
        for j, t in enumerate(twins):
            t[sel] = rk.relabel(p[f"twin{j}_ids"], m).reshape(bshape)
    return merged, ids, twins, np.ones(shape, dtype=bool)


#: Not an id: a point no part has labelled (a refined map's inferred points, before their source's).
_UNLABELLED = np.iinfo(np.int64).min


def _refined_ids(spec, task, store, should_stop):
    """A refined map: the parts of every level task that computed points (each point in exactly
    one), merged; the computed points get their global ids, each inferred point the id of the
    computed point it shares its attractor with (:data:`SOURCE`, a corner of its uniform cell).
    (catalogue, ids, twins' ids, the computed points)."""
    shape = tuple(task.payload["shape"])
    parts = []
    for i in range(int(task.payload["parts"])):  # a level task that computed nothing wrote none
        if should_stop():
            return None
        try:
            parts.append(store.read_part(i))
        except FileNotFoundError:
            continue
    merged, maps = _merged(parts)
    n = math.prod(shape)
    ids = np.full(n, _UNLABELLED, dtype=np.int64)
    n_twins = sum(1 for k in parts[0] if k.startswith("twin")) if parts else 0
    twins = [np.full(n, _UNLABELLED, dtype=np.int64) for _ in range(n_twins)]
    for p, m in zip(parts, maps):
        if (ids[p["index"]] != _UNLABELLED).any():
            raise RuntimeError("a point of a refined map was computed by two level tasks")
        ids[p["index"]] = rk.relabel(p["ids"], m)
        for j, t in enumerate(twins):
            t[p["index"]] = rk.relabel(p[f"twin{j}_ids"], m)
    stored = store.read_whole((COMPUTED, SOURCE))
    computed = stored[COMPUTED].ravel() == 1
    source = stored[SOURCE].ravel()
    if not np.array_equal(ids != _UNLABELLED, computed):
        raise RuntimeError("the level tasks' parts do not label exactly the computed points of the refined map")
    inferred = ~computed
    if not computed[source[inferred]].all():
        raise RuntimeError("an inferred point's source is not a computed point")
    ids[inferred] = ids[source[inferred]]
    return merged, ids.reshape(shape), [t.reshape(shape) for t in twins], computed.reshape(shape)


def _catalogue_values(spec, merged, ids, sensitive, checked) -> dict[str, Any]:
    """The catalogue and the shares. ``checked``: the points with a trajectory (all, or a refined
    map's computed points): the catalogue's exponent means, the robust shares and the sensitive
    share are of them; the fractions are of every point (a refined map's inferred ones too)."""
    tab = rk.catalogue_table(merged)
    n_max = int(spec.options[MAX_ATTRACTORS.name])
    K = tail_length(spec.scan_options)
    found = int(tab["count"].size)
    m = min(found, n_max)
    fr = rk.basin_fractions(ids[checked], None if sensitive is None else sensitive[checked])
    row = {int(o): i for i, o in enumerate(fr["outcome"])}
    # the counts and fractions are of every point (a refined map's catalogue counted its computed ones)
    every = fr if checked.all() else rk.basin_fractions(ids)
    row_all = {int(o): i for i, o in enumerate(every["outcome"])}

    def pad(a, dtype):
        out = np.full((n_max,) + np.shape(a)[1:], fill_value(dtype), dtype=dtype)
        out[:m] = np.asarray(a)[:m]
        return out

    def of_every(key, a):
        """``basin_fractions``' ``key`` of outcome ``a`` over every point (0 where none reaches it)."""
        return every[key][row_all[a]] if a in row_all else 0

    def share(key, a):
        """``basin_fractions``' ``key`` of outcome ``a`` over the checked points (0 where none
        reaches it; NaN without twins)."""
        if sensitive is None:
            return math.nan
        return float(fr[key][row[a]]) if a in row else 0.0

    rep = np.asarray(tab["representative"])[:, :K] if found else np.zeros((0, K, 2))
    out = {
        "attractor_kind": pad(tab["kind"], np.int8),
        "attractor_period": pad(tab["period"], np.int16),
        "attractor_x": pad(rep[..., 0], np.float64),
        "attractor_v": pad(rep[..., 1], np.float64),
        "attractor_lle": pad(tab["lle"], np.float64),
        "attractor_lle2": pad(tab["lle2"], np.float64),
        "attractor_count": pad([of_every("count", a) for a in range(m)], np.int64),
        "attractor_fraction": pad([of_every("fraction", a) for a in range(m)], np.float64),
        "attractor_fraction_stderr": pad([of_every("fraction_stderr", a) for a in range(m)], np.float64),
        "attractor_fraction_robust": pad([share("fraction_robust", a) for a in range(m)], np.float64),
        "attractor_fraction_robust_stderr": pad([share("fraction_stderr_robust", a) for a in range(m)], np.float64),
        "attractors_found": np.int32(found),
    }
    for name, a in (("escaped", rk.ESCAPED_ID), ("unsettled", rk.UNSETTLED_ID)):
        for suffix in ("", "_stderr"):
            out[f"{name}_fraction{suffix}"] = float(of_every(f"fraction{suffix}", a))
            out[f"{name}_fraction_robust{suffix}"] = share(f"fraction{suffix}_robust", a)
    for key in ("sensitive_fraction", "sensitive_fraction_stderr"):
        out[key] = float(fr[key]) if sensitive is not None else math.nan
    out.update(_integrity(spec, ids, rep[:m], n_max))
    return out


def _integrity(spec, ids, rep, n_max) -> dict[str, Any]:
    """LIM and IF of the catalogued attractors (``rep``: (m, K, 2) their strobe points) on the
    grid of ``ids`` (:func:`rayduff_kernels.integrity_measures`), over (x0, v0) whatever the
    axes' order."""
    names = list(spec.axes)
    lab = ids if names == ["x0", "v0"] else ids.T
    x, v = (np.asarray(spec.axes[k], dtype=np.float64) for k in ("x0", "v0"))
    if min(x.size, v.size) < 2:  # no grid step: no disc can be measured
        return {"attractor_lim": np.full(n_max, np.nan), "attractor_integrity_factor": np.full(n_max, np.nan),
                "integrity_resolution": math.nan}
    m = rk.integrity_measures(lab, x, v, list(range(len(rep))), list(rep))
    out = {}
    for key, name in (("lim", "attractor_lim"), ("integrity_factor", "attractor_integrity_factor")):
        col = np.full(n_max, np.nan)
        col[:len(rep)] = m[key]
        out[name] = col
    out["integrity_resolution"] = float(m["resolution"])
    return out


def _metrics(spec, ids, twins, checked) -> dict[str, Any]:
    """Basin entropies and the uncertainty pairs over every point; the twins' pair set over the
    ``checked`` points (those with a trajectory and a twin)."""
    out: dict[str, Any] = {}
    try:
        ent = rk.basin_entropy(ids, ENTROPY_BOX)
        out["basin_entropy"], out["boundary_basin_entropy"] = ent["S_b"], ent["S_bb"]
    except ValueError:  # a grid smaller than one box
        out["basin_entropy"] = out["boundary_basin_entropy"] = math.nan
    ks = separations(spec)
    x = [np.asarray(v, dtype=np.float64) for v in spec.axes.values()]
    # an axis of one point has no step, and the grid then no pairs (ks is empty): 1.0 stands in
    spacing = tuple((a[-1] - a[0]) / (a.size - 1) if a.size > 1 else 1.0 for a in x)
    j = _offset_twin(spec)
    with_twins = bool(twins) and j is not None
    u = rk.grid_uncertainty_exponent(ids, spacing, ks, twin_differ=(twins[j] != ids) if with_twins else None,
                                     twin_checked=checked if with_twins else None,
                                     twin_eps=spec.scan_options.twin_offset * math.sqrt(2.0) if with_twins else None)
    eps, pairs, differ = u["eps"], u["pairs"], u["differ"]
    if not with_twins:  # the twins' set stays in its place, empty
        eps, pairs, differ = np.r_[np.nan, eps], np.r_[0, pairs], np.r_[0, differ]
    out["uncertainty_exponent"], out["uncertainty_exponent_stderr"] = u["alpha"], u["alpha_stderr"]
    out["uncertainty_exponent_u95"] = u["alpha_u95"]
    out["uncertainty_exponent_method"] = np.int8(rk.UNCERTAINTY_METHODS.index(u["method"]))
    out["uncertainty_exponent_lower_bound"] = u["alpha_lower_bound"]
    out.update(uncertainty_eps=eps, uncertainty_pairs=pairs, uncertainty_differ=differ)
    return out
