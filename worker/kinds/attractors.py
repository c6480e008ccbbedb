"""Attractors followed along a parameter: at each value of one swept parameter, the attractors a set of initial conditions reaches and their basin fractions, each attractor keeping its id from value to value.

The kind ``attractors`` (issue 15, item 6). One axis: any model parameter but x0 and v0.

* **Initial conditions**, the same at every parameter value (coordinates ``x0``, ``v0`` over the
  dimension ``initial_condition``): option ``initial_conditions`` = ``grid`` (``ic_x0_num`` x
  ``ic_v0_num`` points, ends included, over [``x0_min``, ``x0_max``] x [``v0_min``, ``v0_max``],
  x0 varying slowest) or ``random`` (``ic_points`` points uniform over that box, from numpy's
  ``default_rng(ic_seed)``). At most :data:`MAX_INITIAL_CONDITIONS` of them.
* **Chunk tasks** (one dask task per block of ``chunk_points`` parameter values; default: enough
  values for 256 trajectories): every initial condition at every value of the block runs
  :func:`rayduff_kernels.simulate` (adaptive duration and every scan option as for the lyapunov
  kind; the kernels' own half-step check on a sample), and each value's trajectories give that
  value's attractors, :func:`rayduff_kernels.identify` (periodic orbits by their cycle points,
  aperiodic attractors by the cells their strobe points occupy). A value's result depends on
  that value's trajectories alone, so it does not depend on the chunking. The task writes the
  value's catalogue (the ``candidate_*`` variables, canonical order: periods ascending,
  aperiodic last), the escaped and unsettled fractions, and ``attractors_found`` last (the
  marker).
* **The reduce** (the stage task ``follow``, after every chunk task): the catalogues are read
  back and each value's attractors are matched to the previous value's (in the axis's order) by
  the Hausdorff distance between their strobe sets, nearest pairs first, within
  ``match_distance`` (:func:`rayduff_kernels.follow_attractors`). A matched attractor keeps its
  id; an unmatched one is born (the next id; ids count in order of birth); one left unmatched
  dies. It writes the variables along ``attractor``.

Options: every :class:`rayduff_kernels.ScanOptions` field but ``samples``, ``twin`` and
``twin_offset`` (``attractor_points``, ``cell_size``, ``cycle_tol`` and ``max_period`` decide how
attractors are told apart), and :data:`OPTIONS` below: ``initial_conditions``, ``x0_min``,
``x0_max``, ``v0_min``, ``v0_max``, ``ic_x0_num``, ``ic_v0_num``, ``ic_points``, ``ic_seed``,
``max_attractors`` (8), ``match_distance`` (0.25), ``chunk_points``.

Dataset (P: the swept parameter's dimension, named after it; ``attractor_id`` and ``candidate``
of length ``max_attractors``; ``attractor_point`` of length K = max(attractor_points,
max_period)). DESIGN CHOICE: the names are the basin kind's (worker/job_attractors.py): the
per-trajectory id is ``attractor`` and the catalogue runs along ``attractor_id``, its variables
prefixed ``attractor_`` (xarray cannot hold a data variable named like a dimension), so a
researcher reads one vocabulary in both kinds.

* written by the chunk tasks, per value: ``attractors_found`` (P) every attractor found there
  (those beyond ``max_attractors`` not stored: the smallest basins), ``escaped_fraction``,
  ``unsettled_fraction`` and their ``_stderr`` (P), ``checked_points``, ``disagreeing_points``
  (P: initial conditions checked at half the step, and those whose outcome disagreed: a
  fraction that a finer step would change says so here), ``resolved`` (P, initial_condition:
  each run's check, -1 not checked, 0 disagrees, 1 agrees); the value's own catalogue
  ``candidate_count``, ``candidate_period``, ``candidate_kind``, ``candidate_lle`` (P,
  candidate), ``candidate_x``, ``candidate_v`` (P, candidate, attractor_point),
  ``candidate_id`` (P, initial_condition: the slot each initial condition reaches, or
  :data:`ESCAPED`, :data:`UNSETTLED`, :data:`NOT_STORED`);
* written by the reduce, along the followed ids: ``attractor_fraction``,
  ``attractor_fraction_stderr`` (P, attractor_id; binomial sqrt(f (1 - f) / n) over the n
  initial conditions; 0 where the attractor was not found at that value: none of the sample
  reached it), ``attractor_count``, ``attractor_period`` (0: aperiodic), ``attractor_kind``
  (regime flags: periodic, quasiperiodic, chaotic, weakly_chaotic), ``attractor_lle`` (mean
  largest exponent), ``attractor_moved`` (distance to its strobe set at the value before; NaN
  where born), ``attractor_x``, ``attractor_v`` (P, attractor_id, attractor_point: a periodic
  attractor's cycle points, its smallest first, then missing; an aperiodic one's last strobe
  points of one trajectory), ``attractor`` (P, initial_condition: the followed id each initial
  condition reaches); per attractor ``first_value``, ``last_value`` (where it was found first
  and last), ``born_after``, ``died_before`` (the values around those: it is born between
  ``born_after`` and ``first_value``, dies between ``last_value`` and ``died_before``; NaN at
  the axis's ends); ``attractors_followed`` (): ids given in all (those beyond
  ``max_attractors`` not stored). Those variables are missing while the job runs, until the
  reduce has run.

Global attributes (beside every kind's): ``parameter`` (the swept one), ``initial_conditions``
(how many), ``initial_conditions_sampling`` (grid or random), ``match_distance``.

A service's points limit counts trajectories, values x initial conditions (:meth:`Attractors.check_limit`).
The findings name each attractor's stretch, birth and death, and where the largest basin passes
from one attractor to another by more than 2 standard errors (a tip).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

import rayduff_kernels as rk
from rayduff_kernels.model import FIELD_NAMES, get_field
from rayduff_kernels.scan import tail_length
from rayduff_kernels.types import REGIME_FLAGS, RESOLVED_FLAGS, SENSITIVE_FLAGS, fill_value
from rayduff_kernels.validation import InputError, Option

from ..kind_support import plotting as P
from ..kind_support import reading as R
from ..kind_support.base import CHUNK_OPTION, Kind, Variable, axis_attrs
from ..kind_support.job_attractors import twin_key
from ..kind_support.simulation import omega_dim, simulate_points
from ..types import LimitExceeded, StageTask
from .lyapunov import EXPONENT_OPTIONS

if TYPE_CHECKING:  # pragma: no cover  (annotations only: matplotlib is imported where a plot is drawn)
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["Attractors", "OPTIONS", "initial_conditions", "catalogue_block", "follow", "ESCAPED", "UNSETTLED",
           "NOT_STORED", "MAX_INITIAL_CONDITIONS"]

#: Outcome codes beside the attractor ids (>= 0) of ``candidate_id`` and ``attractor``.
ESCAPED = rk.ESCAPED_ID
UNSETTLED = rk.UNSETTLED_ID
NOT_STORED = -3
_ID_ATTRS = {"flag_values": [NOT_STORED, UNSETTLED, ESCAPED], "flag_meanings": "not_stored unsettled escaped",
             "comment": "values >= 0 are attractor ids; not_stored: an attractor beyond max_attractors"}

#: Most initial conditions per parameter value.
MAX_INITIAL_CONDITIONS = 100_000

#: Trajectories a chunk task computes at least, where the request does not set chunk_points.
#: DESIGN CHOICE: worker.chunking.default_chunk_points measures a task's fixed cost (~20-30 ms)
#: against 256 trajectories' kernels (~0.35 s); a chunk here holds whole parameter values.
CHUNK_TRAJECTORIES = 256

_X0, _V0 = get_field("x0").option, get_field("v0").option

OPTIONS = (
    Option("initial_conditions", "string", "grid",
           "how the initial conditions (x0, v0), the same at every parameter value, are chosen: grid (ic_x0_num x "
           "ic_v0_num points, ends included, over [x0_min, x0_max] x [v0_min, v0_max]) or random (ic_points points "
           "drawn uniformly over that box with numpy's default_rng(ic_seed))", choices=("grid", "random")),
    _X0.renamed("x0_min", default=-2.0, description="lowest initial displacement x0 (x units)"),
    _X0.renamed("x0_max", default=2.0, description="highest initial displacement x0 (x units), at least x0_min"),
    _V0.renamed("v0_min", default=-2.0, description="lowest initial velocity v0 (x units per time)"),
    _V0.renamed("v0_max", default=2.0, description="highest initial velocity v0 (x units per time), at least v0_min"),
    Option("ic_x0_num", "integer", 10, "initial_conditions grid: points along x0", minimum=1, maximum=1000),
    Option("ic_v0_num", "integer", 10, "initial_conditions grid: points along v0", minimum=1, maximum=1000),
    Option("ic_points", "integer", 100, "initial_conditions random: points drawn", minimum=1,
           maximum=MAX_INITIAL_CONDITIONS),
    Option("ic_seed", "integer", 0, "initial_conditions random: seed of numpy's default_rng", minimum=0,
           maximum=2 ** 32 - 1),
    Option("max_attractors", "integer", 8,
           "attractors stored per parameter value (the largest basins; attractors_found counts them all) and "
           "attractors followed in all (the first born; attractors_followed counts them all)", minimum=1, maximum=256),
    Option("match_distance", "number", 0.25,
           "largest Hausdorff distance (x, v units) between an attractor's strobe sets at consecutive parameter "
           "values for them to be one attractor; choose the parameter's step so that attractors move less than "
           "this from value to value", minimum=0.0, maximum=1e6, exclusive_minimum=True),
    Option("sensitivity", "boolean", True,
           "every initial condition also runs its final-state sensitivity twin at each value (option twin: by "
           "default the initial state moved by twin_offset in x0 and v0; it stops where it reaches its point's "
           "cycle) and is flagged `sensitive` where the twin reaches another attractor or escapes; the robust "
           "fractions are of the initial conditions not flagged; false: no twins (about half the work)"),
    CHUNK_OPTION.renamed("chunk_points", default=None, maximum=10 ** 6, description=(
        "parameter values per chunk (dask task and zarr chunk); changes how the work is split, never the result. "
        f"Default: enough values for {CHUNK_TRAJECTORIES} trajectories, at least one")),
)

#: What each chunk task needs of simulate.
_SIM_KEYS = ("regime", "period", "tail", "cycle", "lle", "lle2", "resolved")
#: What it needs of each sensitivity twin (what identify reads).
_TWIN_KEYS = ("regime", "period", "tail", "cycle", "lle", "lle2")

_U = {"units": "1"}


def initial_conditions(options: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The initial conditions (x0, v0), each a 1-D float64 array, of resolved ``options``."""
    lo_x, hi_x, lo_v, hi_v = (float(options[k]) for k in ("x0_min", "x0_max", "v0_min", "v0_max"))
    if options["initial_conditions"] == "random":
        rng = np.random.default_rng(int(options["ic_seed"]))
        n = int(options["ic_points"])
        return rng.uniform(lo_x, hi_x, n), rng.uniform(lo_v, hi_v, n)
    x0, v0 = np.meshgrid(np.linspace(lo_x, hi_x, int(options["ic_x0_num"])),
                         np.linspace(lo_v, hi_v, int(options["ic_v0_num"])), indexing="ij")
    return x0.ravel(), v0.ravel()


def _check_options(resolved: dict[str, Any], given: Mapping[str, Any]) -> None:
    for lo, hi in (("x0_min", "x0_max"), ("v0_min", "v0_max")):
        if resolved[hi] < resolved[lo]:
            raise InputError(("options", hi if hi in given else lo),
                             f"{hi} ({resolved[hi]}) must be at least {lo} ({resolved[lo]})", code="out_of_range")
    n = resolved["ic_x0_num"] * resolved["ic_v0_num"]
    if resolved["initial_conditions"] == "grid" and n > MAX_INITIAL_CONDITIONS:
        raise InputError(("options", "ic_v0_num" if "ic_v0_num" in given else "ic_x0_num"),
                         f"ic_x0_num x ic_v0_num = {n} initial conditions, more than {MAX_INITIAL_CONDITIONS}",
                         code="out_of_range")


def _n_initial(options: Mapping[str, Any]) -> int:
    if options["initial_conditions"] == "random":
        return int(options["ic_points"])
    return int(options["ic_x0_num"]) * int(options["ic_v0_num"])


def _filled(shape, dtype) -> np.ndarray:
    return np.full(shape, fill_value(dtype), dtype=dtype)


def catalogue_block(results: Mapping[str, np.ndarray], n_values: int, n_initial: int, options,
                    max_attractors: int) -> dict[str, np.ndarray]:
    """The chunk-task variables of ``n_values`` parameter values from ``results`` (simulate's
    outputs :data:`_SIM_KEYS`, value-major: value i's initial conditions are rows i*n_initial
    .. (i+1)*n_initial - 1). ``options``: the kernels' :class:`rayduff_kernels.ScanOptions`."""
    M, K = max_attractors, tail_length(options)
    out = {
        "attractors_found": _filled(n_values, "int16"),
        "escaped_fraction": _filled(n_values, "float64"), "escaped_fraction_stderr": _filled(n_values, "float64"),
        "unsettled_fraction": _filled(n_values, "float64"), "unsettled_fraction_stderr": _filled(n_values, "float64"),
        "checked_points": _filled(n_values, "int32"), "disagreeing_points": _filled(n_values, "int32"),
        "candidate_count": _filled((n_values, M), "int32"), "candidate_period": _filled((n_values, M), "int16"),
        "candidate_kind": _filled((n_values, M), "int8"), "candidate_lle": _filled((n_values, M), "float64"),
        "candidate_x": _filled((n_values, M, K), "float64"), "candidate_v": _filled((n_values, M, K), "float64"),
        "candidate_id": _filled((n_values, n_initial), "int16"),
        "resolved": _filled((n_values, n_initial), "int8"),
    }
    n_twins = 0
    while twin_key(n_twins, "regime") in results:
        n_twins += 1
    out["sensitive"] = np.full((n_values, n_initial), -1, dtype=np.int8)  # -1: not checked (no twins)
    for i in range(n_values):
        rows = slice(i * n_initial, (i + 1) * n_initial)
        part = {k: np.asarray(results[k])[rows] for k in _SIM_KEYS}
        twins = [{k: np.asarray(results[twin_key(j, k)])[rows] for k in _TWIN_KEYS} for j in range(n_twins)]
        # points and twins identified together, so their ids compare; only the points count
        all_ids, cat = rk.identify([part] + twins, options, counted=[True] + [False] * n_twins)
        ids = all_ids[0]
        if n_twins:
            out["sensitive"][i] = rk.sensitivity_flags(ids, *all_ids[1:])
        tab = rk.catalogue_table(cat)
        reached = np.flatnonzero(tab["count"] > 0)  # a twin's own attractor, no point reaching it, is not one
        found = reached.size
        # the largest basins are stored (ties: canonical order), in canonical order
        keep = np.sort(reached[np.lexsort((reached, -tab["count"][reached]))][:M])
        slot = np.full(tab["count"].size, NOT_STORED, dtype=np.int64)
        slot[keep] = np.arange(keep.size)
        k = keep.size
        local = np.asarray(ids, dtype=np.int64).copy()
        local[local >= 0] = slot[local[local >= 0]]
        out["candidate_id"][i] = local
        out["candidate_count"][i, :k] = tab["count"][keep]
        out["candidate_period"][i, :k] = tab["period"][keep]
        out["candidate_kind"][i, :k] = tab["kind"][keep]
        out["candidate_lle"][i, :k] = tab["lle"][keep]
        out["candidate_x"][i, :k] = tab["representative"][keep, :, 0]
        out["candidate_v"][i, :k] = tab["representative"][keep, :, 1]
        for name, code in (("escaped", ESCAPED), ("unsettled", UNSETTLED)):
            out[f"{name}_fraction"][i], out[f"{name}_fraction_stderr"][i] = rk.binomial_share(np.sum(ids == code),
                                                                                             n_initial)
        resolved = part["resolved"]
        out["resolved"][i] = resolved
        out["checked_points"][i] = int(np.sum(resolved >= 0))
        out["disagreeing_points"][i] = int(np.sum(resolved == 0))
        out["attractors_found"][i] = found  # the marker: written last (Kind.marker)
    return out


def follow(candidates: Mapping[str, np.ndarray], values: np.ndarray, max_attractors: int,
           max_distance: float, grid: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """The reduce: the variables along ``attractor`` from every value's catalogue (the
    ``candidate_*`` and ``candidate_id`` arrays of the whole axis, as stored: fill values in
    empty slots), ``values`` the parameter's values in the axis's order. ``grid``: the initial
    conditions' coordinates (x0 (n,), v0 (m,)) where they are a grid (x0 slowest): each value's
    integrity measures come from it (:func:`integrity`); None (random points): NaN."""
    count = np.asarray(candidates["candidate_count"])
    cx, cv = np.asarray(candidates["candidate_x"]), np.asarray(candidates["candidate_v"])
    n_val, M = count.shape
    K = cx.shape[2]
    cid = np.asarray(candidates["candidate_id"])
    n_initial = cid.shape[1]
    slots = [np.flatnonzero(count[i] > 0) for i in range(n_val)]  # the stored slots are 0 .. k-1
    sets = [[np.stack([cx[i, j], cv[i, j]], axis=-1) for j in slots[i]] for i in range(n_val)]
    ids, distances, n_ids = rk.follow_attractors(sets, max_distance)
    S = min(n_ids, max_attractors)
    out = {
        "attractor_fraction": np.full((n_val, M), np.nan), "attractor_fraction_stderr": np.full((n_val, M), np.nan),
        "attractor_count": _filled((n_val, M), "int32"), "attractor_period": _filled((n_val, M), "int16"),
        "attractor_kind": _filled((n_val, M), "int8"), "attractor_lle": np.full((n_val, M), np.nan),
        "attractor_moved": np.full((n_val, M), np.nan),
        "attractor_x": np.full((n_val, M, K), np.nan), "attractor_v": np.full((n_val, M, K), np.nan),
        "attractor": _filled((n_val, n_initial), "int16"),
        "first_value": np.full(M, np.nan), "last_value": np.full(M, np.nan),
        "born_after": np.full(M, np.nan), "died_before": np.full(M, np.nan),
        "attractors_followed": np.int32(n_ids),
    }
    out["attractor_fraction"][:, :S] = 0.0  # an attractor not found at a value: none of the sample reached it
    out["attractor_fraction_stderr"][:, :S] = 0.0
    out["attractor_count"][:, :S] = 0
    present = np.zeros((n_val, max(S, 1)), dtype=bool)
    for i in range(n_val):
        track = np.full(M, NOT_STORED, dtype=np.int64)
        for j, a, d in zip(slots[i], ids[i], distances[i]):
            if a >= S:
                continue
            track[j] = a
            present[i, a] = True
            out["attractor_fraction"][i, a], out["attractor_fraction_stderr"][i, a] = rk.binomial_share(count[i, j],
                                                                                                     n_initial)
            out["attractor_count"][i, a] = count[i, j]
            for src, dst in (("candidate_period", "attractor_period"), ("candidate_kind", "attractor_kind"),
                             ("candidate_lle", "attractor_lle")):
                out[dst][i, a] = candidates[src][i, j]
            out["attractor_moved"][i, a] = d
            out["attractor_x"][i, a] = cx[i, j]
            out["attractor_v"][i, a] = cv[i, j]
        c = cid[i].astype(np.int64)
        c[c >= 0] = track[c[c >= 0]]
        out["attractor"][i] = c
    out.update(robust_fractions(out["attractor"], candidates.get("sensitive"), M))
    out.update(integrity(out["attractor"], out["attractor_x"], out["attractor_v"], present[:, :S], grid))
    out.update(tipping(out["attractor"], M))
    for a in range(S):
        where = np.flatnonzero(present[:, a])
        first, last = int(where[0]), int(where[-1])
        out["first_value"][a], out["last_value"][a] = values[first], values[last]
        if first > 0:
            out["born_after"][a] = values[first - 1]
        if last < n_val - 1:
            out["died_before"][a] = values[last + 1]
    return out


def integrity(ids: np.ndarray, ax: np.ndarray, av: np.ndarray, present: np.ndarray,
              grid: tuple[np.ndarray, np.ndarray] | None) -> dict[str, np.ndarray]:
    """LIM and IF of each followed attractor at each value (:func:`rayduff_kernels.integrity_measures`
    over the initial-condition grid ``grid``; ``ids`` (P, n_initial) the followed ids, ``ax``,
    ``av`` (P, M, K) their strobe points, ``present`` (P, S) where each is found): (P, M) arrays,
    0 where an attractor is not found (no basin is left), NaN beyond the stored ones or without
    a grid."""
    n_val, M = ax.shape[:2]
    out = {"attractor_lim": np.full((n_val, M), np.nan), "attractor_integrity_factor": np.full((n_val, M), np.nan),
           "integrity_resolution": np.float64(np.nan)}
    if grid is None or min(grid[0].size, grid[1].size) < 2:  # random points, or a grid without a step
        return out
    x, v = grid
    S = present.shape[1]
    for i in range(n_val):
        lab = np.asarray(ids[i], dtype=np.int64).reshape(x.size, v.size)
        pts = [np.stack([ax[i, a], av[i, a]], axis=-1) for a in range(S)]
        m = rk.integrity_measures(lab, x, v, list(range(S)), pts)
        out["attractor_lim"][i, :S] = np.where(present[i], m["lim"], 0.0)
        out["attractor_integrity_factor"][i, :S] = np.where(present[i], m["integrity_factor"], 0.0)
        out["integrity_resolution"] = np.float64(m["resolution"])
    return out


def robust_fractions(ids: np.ndarray, sensitive: np.ndarray | None, M: int) -> dict[str, np.ndarray]:
    """Per value: the share of the initial conditions flagged sensitive (their twin reached
    another outcome) and each followed attractor's basin fraction among the others (the robust
    fraction), each with its binomial standard error; NaN without twins (``sensitive`` None or
    -1, not checked). ``ids`` (P, n_initial) the followed ids."""
    n_val, n = ids.shape
    out = {"attractor_fraction_robust": np.full((n_val, M), np.nan),
           "attractor_fraction_robust_stderr": np.full((n_val, M), np.nan),
           "sensitive_fraction": np.full(n_val, np.nan), "sensitive_fraction_stderr": np.full(n_val, np.nan)}
    if sensitive is None:
        return out
    sensitive = np.asarray(sensitive)
    for i in range(n_val):
        if np.any(sensitive[i] < 0):
            continue  # not checked
        flagged = sensitive[i] == 1
        out["sensitive_fraction"][i], out["sensitive_fraction_stderr"][i] = rk.binomial_share(int(flagged.sum()), n)
        robust = ids[i][~flagged]
        counts = np.array([np.sum(robust == a) for a in range(M)])
        out["attractor_fraction_robust"][i], out["attractor_fraction_robust_stderr"][i] = rk.binomial_share(
            counts, robust.size)
    return out


#: Where an initial condition can go at the next value, after the M ids (the ``tip_to`` coordinate).
TIP_OUTCOMES = (ESCAPED, UNSETTLED, NOT_STORED)


def tip_targets(M: int) -> np.ndarray:
    """The ``tip_to`` coordinate: the ids 0 .. M-1, then :data:`TIP_OUTCOMES`."""
    return np.r_[np.arange(M), np.asarray(TIP_OUTCOMES)].astype(np.int16)


def tipping(ids: np.ndarray, M: int) -> dict[str, np.ndarray]:
    """The tipping matrix between consecutive values: for each attractor a at value k, the share
    of its basin (the initial conditions reaching a at k) that reaches each target at value k + 1
    from the same initial conditions (:func:`tip_targets`: the ids, escape, unsettled, an
    attractor not stored), with its binomial standard error sqrt(p (1 - p) / n_a). ``ids`` (P,
    n_initial) the followed ids; returns (P, M, M + 3) arrays, NaN at the last value and where
    a is not found at k (rows sum to 1 elsewhere)."""
    n_val = ids.shape[0]
    targets = tip_targets(M)
    share = np.full((n_val, M, targets.size), np.nan)
    se = np.full((n_val, M, targets.size), np.nan)
    for k in range(n_val - 1):
        now, nxt = ids[k].astype(np.int64), ids[k + 1].astype(np.int64)
        col = np.where(nxt >= 0, nxt, M - 1 - nxt)  # each initial condition's column at k + 1: -1 -> M, ...
        for a in range(M):
            mine = now == a
            n_a = int(mine.sum())
            if n_a == 0:
                continue
            counts = np.bincount(col[mine], minlength=targets.size)
            share[k, a], se[k, a] = rk.binomial_share(counts, n_a)
    return {"tipping": share, "tipping_stderr": se}


def ic_grid(options: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """The initial conditions' grid coordinates (x0, v0) of resolved ``options`` (None: random points)."""
    if options["initial_conditions"] == "random":
        return None
    return (np.linspace(float(options["x0_min"]), float(options["x0_max"]), int(options["ic_x0_num"])),
            np.linspace(float(options["v0_min"]), float(options["v0_max"]), int(options["ic_v0_num"])))


class Attractors(Kind):
    name = "attractors"
    title = "Attractors followed along a parameter"
    description = (
        "For each value of one parameter, the attractors a set of initial conditions (a grid over x0, v0, or seeded "
        "random points) reaches, with their basin fractions and standard errors, period, kind and strobe points; each "
        "attractor matched to the previous value's by the distance between their strobe sets, so it keeps its id: "
        "where attractors are born, die and tip. One task per block of parameter values; the matching is a reduce."
    )
    min_axes = max_axes = 1
    axis_names = tuple(n for n in FIELD_NAMES if n not in ("x0", "v0"))
    marker = "attractors_found"
    scan_options = {name: None for name in EXPONENT_OPTIONS}
    fixed_scan_options = {"samples": 1}
    tangents = 2
    extra_options = OPTIONS

    # ---------------------------------------------------------------- inputs
    def adjust_defaults(self, resolved, given):
        _check_options(resolved, given)
        if "chunk_points" not in given:
            resolved["chunk_points"] = max(1, -(-CHUNK_TRAJECTORIES // _n_initial(resolved)))

    def check_limit(self, lengths, options, max_points):
        n_values, n_ic = math.prod(lengths.values()), _n_initial(options)
        if n_values * n_ic > max_points:
            field = "ic_points" if options["initial_conditions"] == "random" else "ic_v0_num"
            raise LimitExceeded(("options", field), f"{n_values} parameter values x {n_ic} initial conditions = "
                                                    f"{n_values * n_ic} trajectories, more than this service's limit "
                                                    f"of {max_points} per job")

    def check_inputs(self, resolved, params, options):
        for name in ("x0", "v0"):
            if name in params:
                raise InputError(("params", name), "the attractors kind takes its initial conditions from the "
                                                   "options initial_conditions, x0_min ... v0_max, not from params",
                                 code="not_allowed")

    def varied(self, spec):
        return tuple(spec.axes) + ("x0", "v0")

    def attrs(self, spec):
        return {"parameter": self.parameter(spec), "initial_conditions": _n_initial(spec.options),
                "initial_conditions_sampling": spec.options["initial_conditions"],
                "match_distance": float(spec.options["match_distance"])}

    @staticmethod
    def parameter(spec) -> str:
        return next(iter(spec.axes))

    # ---------------------------------------------------------------- layout
    def step_dim(self, spec):
        return omega_dim(spec)

    def trailing_dims(self, spec):
        M = spec.options["max_attractors"]
        return {"attractor_id": M, "candidate": M, "attractor_point": tail_length(spec.scan_options),
                "initial_condition": _n_initial(spec.options), "tip_to": M + len(TIP_OUTCOMES)}

    def coords(self, spec):
        out = super().coords(spec)
        x0, v0 = initial_conditions(spec.options)
        out["x0"] = (("initial_condition",), x0, axis_attrs("x0"))
        out["v0"] = (("initial_condition",), v0, axis_attrs("v0"))
        out["tip_to"] = (("tip_to",), tip_targets(int(spec.options["max_attractors"])),
                         {"long_name": "where a basin's initial conditions go at the next value", **_ID_ATTRS})
        return out

    def variables(self, spec):
        p = self.parameter(spec)
        P, PC, PA, IC = (p,), (p, "candidate"), (p, "attractor_id"), (p, "initial_condition")
        fl = "float64"
        ids = dict(_ID_ATTRS)
        return [
            Variable("escaped_fraction", P, fl, {"long_name": "share of the initial conditions that escape", **_U}),
            Variable("escaped_fraction_stderr", P, fl, {"long_name": "standard error of escaped_fraction", **_U}),
            Variable("unsettled_fraction", P, fl, {"long_name": "share of the initial conditions not settled", **_U}),
            Variable("unsettled_fraction_stderr", P, fl, {"long_name": "standard error of unsettled_fraction", **_U}),
            Variable("checked_points", P, "int32",
                     {"long_name": "initial conditions run again at half the step", **_U}),
            Variable("disagreeing_points", P, "int32",
                     {"long_name": "checked initial conditions whose outcome changed at half the step", **_U}),
            Variable("candidate_count", PC, "int32",
                     {"long_name": "initial conditions reaching the value's attractor (its own catalogue, canonical "
                                   "order)", **_U}),
            Variable("candidate_period", PC, "int16", {"long_name": "period of the value's attractor (0: aperiodic)",
                                                       **_U}),
            Variable("candidate_kind", PC, "int8", {"long_name": "kind of the value's attractor", **REGIME_FLAGS}),
            Variable("candidate_lle", PC, fl, {"long_name": "mean largest Lyapunov exponent on the value's attractor",
                                               "units": "1"}),
            Variable("candidate_x", PC + ("attractor_point",), fl, {"long_name": "strobe points x(nT) of the value's attractor",
                                                          **_U}),
            Variable("candidate_v", PC + ("attractor_point",), fl, {"long_name": "strobe points x'(nT) of the value's attractor",
                                                          **_U}),
            Variable("candidate_id", IC, "int16", {"long_name": "the value's attractor each initial condition reaches",
                                                   **ids}),
            Variable("resolved", IC, "int8", {"long_name": "half-step resolution check of the initial condition's run",
                                              **RESOLVED_FLAGS}),
            Variable("attractor_fraction", PA, fl, {"long_name": "basin fraction (share of the initial conditions)", **_U}),
            Variable("attractor_fraction_stderr", PA, fl, {"long_name": "standard error of the basin fraction, "
                                                              "sqrt(f (1 - f) / n)", **_U}),
            Variable("attractor_count", PA, "int32", {"long_name": "initial conditions reaching the attractor", **_U}),
            Variable("attractor_period", PA, "int16", {"long_name": "period in forcing periods (0: aperiodic)", **_U}),
            Variable("attractor_kind", PA, "int8", {"long_name": "kind of the attractor", **REGIME_FLAGS}),
            Variable("attractor_lle", PA, fl, {"long_name": "mean largest Lyapunov exponent of its trajectories", **_U}),
            Variable("attractor_moved", PA, fl, {"long_name": "Hausdorff distance to its strobe set at the value before "
                                                             "(NaN: born here)", **_U}),
            Variable("attractor_x", PA + ("attractor_point",), fl, {"long_name": "strobe points x(nT) on the attractor", **_U}),
            Variable("attractor_v", PA + ("attractor_point",), fl, {"long_name": "strobe points x'(nT) on the attractor", **_U}),
            Variable("attractor", IC, "int16", {"long_name": "the attractor each initial condition reaches", **ids}),
            Variable("first_value", ("attractor_id",), fl, {"long_name": f"{p} where the attractor is found first", **_U}),
            Variable("last_value", ("attractor_id",), fl, {"long_name": f"{p} where the attractor is found last", **_U}),
            Variable("born_after", ("attractor_id",), fl,
                     {"long_name": f"{p} before first_value (the attractor is born between the two; NaN: found at "
                                   "the axis's first value)", **_U}),
            Variable("died_before", ("attractor_id",), fl,
                     {"long_name": f"{p} after last_value (the attractor dies between the two; NaN: found at the "
                                   "axis's last value)", **_U}),
            Variable("attractors_followed", (), "int32",
                     {"long_name": "attractor ids given along the parameter (those beyond max_attractors not stored)",
                      **_U}),
            Variable("attractors_found", P, "int16", {"long_name": "attractors found at the value", **_U}),
            Variable("attractor_lim", PA, fl,
                     {"long_name": "local integrity measure LIM: radius of the largest disc centred on the attractor's "
                                   "strobe points inside its basin (x, v units; 0 where it is not found; NaN for random "
                                   "initial conditions; its global integrity measure is attractor_fraction)",
                      "uncertainty": "integrity_resolution", **_U}),
            Variable("attractor_integrity_factor", PA, fl,
                     {"long_name": "integrity factor IF: radius of the largest disc anywhere in its basin (x, v units)",
                      "uncertainty": "integrity_resolution", **_U}),
            Variable("sensitive", IC, "int8", {"long_name": "final-state sensitivity: the initial condition's twin "
                                                            "reached another outcome at this value", **SENSITIVE_FLAGS}),
            Variable("sensitive_fraction", P, fl, {"long_name": "share of the initial conditions flagged sensitive "
                                                                "(NaN: no twins)", **_U}),
            Variable("sensitive_fraction_stderr", P, fl, {"long_name": "standard error of sensitive_fraction", **_U}),
            Variable("attractor_fraction_robust", PA, fl,
                     {"long_name": "basin fraction among the initial conditions not flagged sensitive (NaN: no twins)",
                      **_U}),
            Variable("attractor_fraction_robust_stderr", PA, fl,
                     {"long_name": "standard error of the robust basin fraction", **_U}),
            Variable("tipping", PA + ("tip_to",), fl,
                     {"long_name": "tipping matrix: share of the attractor's basin at this value (the initial "
                                   "conditions reaching it) that reaches each target at the next value (NaN at the "
                                   "last value and where it is not found; rows sum to 1)", **_U}),
            Variable("tipping_stderr", PA + ("tip_to",), fl,
                     {"long_name": "binomial standard error of the tipping share, sqrt(p (1 - p) / n)", **_U}),
            Variable("integrity_resolution", (), fl,
                     {"long_name": "uncertainty of attractor_lim and attractor_integrity_factor: the initial-condition "
                                   "grid's step (x, v units)", **_U}),
        ]

    # ---------------------------------------------------------------- computing
    def compute_block(self, spec, block, should_stop):
        name = self.parameter(spec)
        values = np.asarray(spec.axes[name][block[name]], dtype=float)
        x0, v0 = initial_conditions(spec.options)
        n_ic, n_val = x0.size, values.size
        points = {name: np.repeat(values, n_ic), "x0": np.tile(x0, n_val), "v0": np.tile(v0, n_val)}
        twins = _TWIN_KEYS if spec.options["sensitivity"] else ()
        flat = simulate_points(spec, points, n_val * n_ic, should_stop, tangents=self.tangents, keys=_SIM_KEYS,
                               twin_keys=twins)
        if flat is None:
            return None
        return catalogue_block(flat, n_val, n_ic, spec.scan_options, spec.options["max_attractors"])

    def stage_tasks(self, spec, plan):
        return tuple(super().stage_tasks(spec, plan)) + (
            StageTask("follow", depends_on=tuple(range(plan.n_chunks)), cost=0.01 * plan.n_chunks),)

    def run_stage_task(self, spec, task, store, should_stop):
        if task.name != "follow":
            return super().run_stage_task(spec, task, store, should_stop)
        candidates = store.read_whole(("candidate_count", "candidate_period", "candidate_kind", "candidate_lle",
                                        "candidate_x", "candidate_v", "candidate_id", "sensitive"))
        name = self.parameter(spec)
        out = follow(candidates, np.asarray(spec.axes[name], dtype=float), spec.options["max_attractors"],
                     spec.options["match_distance"], ic_grid(spec.options))
        if should_stop():
            return None
        store.write_whole(out)
        return int(len(spec.axes[name]))

    # ---------------------------------------------------------------- presentation
    def plot(self, ds, overlay=None):
        """Top: each attractor's basin fraction against the parameter (a line per attractor, its
        standard error as a band), the escaped and unsettled fractions dashed; bottom: where each
        attractor lies, its strobe points x(nT) against the parameter in its colour."""
        return _plot(ds)

    def findings(self, ds, overlay=None):
        """Each attractor in words: its kind, where it is found, born and dies, its basin fraction;
        where the largest basin passes from one attractor to another."""
        return _findings(ds), []


def _kind_name(ds, a: int) -> str:
    """The attractor's kinds and periods in words: each distinct (kind, period) it has where it is
    found along the parameter, in code order."""
    kinds = np.asarray(ds["attractor_kind"].isel(attractor_id=a).values, dtype=float)
    periods = np.asarray(ds["attractor_period"].isel(attractor_id=a).values, dtype=float)
    ok = np.nan_to_num(np.asarray(ds["attractor_fraction"].isel(attractor_id=a).values, dtype=float)) > 0  # found there
    if not ok.any():
        return "?"

    names = REGIME_FLAGS["flag_meanings"].split()
    pairs = sorted(set(zip(kinds[ok].astype(int), periods[ok].astype(int))))
    return ", ".join(R.kind_words(names[k], p) for k, p in pairs)


def _followed(ds) -> int:
    n = np.asarray(ds["attractors_followed"].values, dtype=float)
    return int(min(ds.sizes["attractor_id"], n)) if np.isfinite(n) else 0


def _plot(ds: xr.Dataset) -> Figure:
    p = ds.attrs.get("parameter") or ds["attractor_fraction"].dims[0]
    xs = P.coord(ds, p)
    xv = np.asarray(xs.values, dtype=float)
    erosion = "attractor_integrity_factor" in ds and np.isfinite(np.asarray(ds["attractor_integrity_factor"].values,
                                                                            dtype=float)).any()
    fig = P.Figure(figsize=(9, 9.5 if erosion else 7), layout="constrained")
    axes = fig.subplots(3 if erosion else 2, 1, sharex=True, height_ratios=[1.4, 1, 1] if erosion else [1.4, 1])
    top, bottom = axes[0], axes[1]
    for a in range(_followed(ds)):
        colour = f"C{a % 10}"
        f = np.asarray(ds["attractor_fraction"].isel(attractor_id=a).values, dtype=float)
        se = np.asarray(ds["attractor_fraction_stderr"].isel(attractor_id=a).values, dtype=float)
        top.fill_between(xv, f - se, f + se, color=colour, alpha=0.2, lw=0)
        top.plot(xv, f, color=colour, marker="o", ms=3, lw=1.3, label=f"attractor {a} ({_kind_name(ds, a)})")
        xsb = np.asarray(ds["attractor_x"].isel(attractor_id=a).values, dtype=float)
        bottom.plot(np.repeat(xv[:, None], xsb.shape[1], axis=1).ravel(), xsb.ravel(), "o", color=colour, ms=3.5)
    for name, style in (("escaped_fraction", "--"), ("unsettled_fraction", ":")):
        top.plot(xv, np.asarray(ds[name].values, dtype=float), color="0.35", ls=style, lw=1.1,
                 label=name.replace("_", " "))
    top.set_ylim(-0.02, 1.02)
    top.set_ylabel("basin fraction")
    top.legend(fontsize=7, loc="best", framealpha=0.85)
    n = ds.attrs.get("initial_conditions")
    top.set_title(f"basin fractions of {n} initial conditions (band: ± standard error)", fontsize=9)
    bottom.set_ylabel(P.label(ds["attractor_x"], "attractor_x"))
    if not erosion:
        bottom.set_xlabel(P.label(xs, p))
    bottom.set_title("where each attractor lies: its strobe points", fontsize=9)
    if erosion:
        _erosion_profile(axes[2], ds, xv, p, xs)
    P.title(fig, ds, f"Attractors followed in {p}", exclude=(p,))
    return fig


def _erosion_profile(ax, ds, xv, p, xs) -> None:
    """The erosion profile: each attractor's integrity factor (solid) and local integrity measure
    (dashed) against the parameter, in its colour (x, v units; the bar: the grid step)."""
    h = float(ds["integrity_resolution"])
    for a in range(_followed(ds)):
        colour = f"C{a % 10}"
        for name, style in (("attractor_integrity_factor", "-"), ("attractor_lim", "--")):
            ax.plot(xv, np.asarray(ds[name].isel(attractor_id=a).values, dtype=float), color=colour, ls=style,
                    marker="o", ms=2.5, lw=1.2)
    ax.plot([], [], color="0.3", ls="-", label="integrity factor IF (largest disc in the basin)")
    ax.plot([], [], color="0.3", ls="--", label="LIM (largest disc around the attractor)")
    ax.set_ylabel(f"radius (grid step {P.fmt(h)})")
    ax.set_xlabel(P.label(xs, p))
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7, loc="best", framealpha=0.85)
    ax.set_title("erosion profile: the basins' safe discs", fontsize=9)


def _findings(ds) -> str:
    p = ds.attrs.get("parameter") or ds["attractor_fraction"].dims[0]
    n_ids = _followed(ds)
    total = int(np.nan_to_num(np.asarray(ds["attractors_followed"].values, dtype=float)))
    parts = [f"{total} attractor{'s' if total != 1 else ''} followed along {p} from "
             f"{ds.attrs.get('initial_conditions')} initial conditions"
             + (f" ({n_ids} stored)" if total > n_ids else "") + "."]
    for a in range(n_ids):
        sel = ds.isel(attractor_id=a)
        first, last = float(sel["first_value"]), float(sel["last_value"])
        born, died = float(sel["born_after"]), float(sel["died_before"])
        f = np.asarray(sel["attractor_fraction"].values, dtype=float)
        on = f > 0
        text = f"Attractor {a} ({_kind_name(ds, a)}) is found for {p} from {P.fmt(first)} to {P.fmt(last)}"
        if np.isfinite(born):
            text += f", born between {P.fmt(born)} and {P.fmt(first)}"
        if np.isfinite(died):
            text += f", dies between {P.fmt(last)} and {P.fmt(died)}"
        if on.any():
            text += f"; its basin fraction ranges {f[on].min():.3g} to {f[on].max():.3g}"
        text += _erosion_words(ds, sel, p, on)
        parts.append(text + ".")
    if n_ids > 1:
        tips = _tips(ds, p, n_ids)
        if tips:
            parts.append("The largest basin passes " + "; ".join(tips) + ".")
    esc = np.asarray(ds["escaped_fraction"].values, dtype=float)
    if np.isfinite(esc).any():
        parts.append(f"Escaped fraction {np.nanmin(esc):.3g} to {np.nanmax(esc):.3g}.")
    uns = np.asarray(ds["unsettled_fraction"].values, dtype=float)
    if np.nanmax(uns, initial=0.0) > 0:
        parts.append(f"Unsettled fraction up to {np.nanmax(uns):.3g}.")
    bad = np.asarray(ds["disagreeing_points"].values, dtype=float)
    if np.nansum(bad) > 0:
        parts.append(f"{int(np.nansum(bad))} of {int(np.nansum(ds['checked_points'].values))} initial conditions "
                     "checked at half the step changed outcome.")
    return " ".join(parts)


def _erosion_words(ds, sel, p: str, on: np.ndarray) -> str:
    """How the attractor's integrity factor changes where it is found: its largest and smallest
    safe disc, and where (empty without integrity measures)."""
    if "attractor_integrity_factor" not in ds:
        return ""
    r = np.asarray(sel["attractor_integrity_factor"].values, dtype=float)
    ok = on & np.isfinite(r)
    if not ok.any():
        return ""
    xv = np.asarray(ds[p].values, dtype=float)
    hi, lo = int(np.flatnonzero(ok)[np.argmax(r[ok])]), int(np.flatnonzero(ok)[np.argmin(r[ok])])
    return (f"; its integrity factor (largest safe disc) {r[hi]:.3g} at {p} = {P.fmt(xv[hi])}, {r[lo]:.3g} at "
            f"{P.fmt(xv[lo])} (grid step {P.fmt(float(ds['integrity_resolution']))})")


def _tips(ds, p: str, n_ids: int) -> list[str]:
    """Where the largest basin passes from one attractor to another, in words. A value has a
    leader only where its largest fraction exceeds the second by more than 2 standard errors of
    their difference (sqrt(se1^2 + se2^2)), so sampling noise between two like basins (the two
    wells of a symmetric oscillator) is no tip."""
    f = np.nan_to_num(np.asarray(ds["attractor_fraction"].isel(attractor_id=slice(0, n_ids)).values, dtype=float))
    se = np.nan_to_num(np.asarray(ds["attractor_fraction_stderr"].isel(attractor_id=slice(0, n_ids)).values, dtype=float))
    xv = np.asarray(ds[p].values, dtype=float)
    out, last = [], None
    for i in range(f.shape[0]):
        order = np.argsort(-f[i], kind="stable")
        a, b = int(order[0]), int(order[1])
        if f[i, a] - f[i, b] <= 2.0 * math.hypot(se[i, a], se[i, b]):
            continue
        if last is not None and last[1] != a:
            out.append(f"from attractor {last[1]} to {a} between {P.fmt(xv[last[0]])} and {P.fmt(xv[i])}")
        last = (i, a)
    return out
