"""Final-state sensitivity: each point's twin run, the per-point flag, and perturbed-pair sampling.

In the fractal parts of a basin the outcome itself changes under any finite error, the
integrator's included (issue 15, item 5; ../shared/notes/attractors.md). A point is flagged
*sensitive* when its twin reaches another outcome: another attractor, escape, or unsettled.
The twin (``options.twin``) is

* ``offset`` [default]: the same step, initial state (x0 + ``twin_offset``, v0 +
  ``twin_offset``) [1e-6]. It runs after the points, with their outcomes as targets: a twin
  that reaches its periodic point's cycle stops there (:func:`simulate_twins`), so it costs
  less than one more trajectory per point;
* ``half_step``: the same initial state at half the step (twice the steps per period), the
  test of step dependence itself; it costs two trajectories per point;
* ``both``: the two, flagged when either differs.

DESIGN CHOICE: offset by default: it costs half as much, and neither twin catches every point
whose outcome is a sample. Measured on 40 random points of a fractal double-well basin (gamma
= -1, mu = 0.25, F = 0.2, Omega = 1.2; DOP853 itself changes 9 of the 40 outcomes between rtol
1e-12 and 1e-13): offset 1e-6 flagged 15, and 8 of the other 25 disagree with DOP853 at 1e-13;
half step flagged 18, and 6 of the other 22 disagree; offsets 1e-4 and 1e-3 did no better.
A single twin is one sample of the outcome's variability: where outcomes are a coin toss
it flags about half of the points. Basin fractions without flagged points are therefore
fractions of the points that looked robust, not of robust points.

Flags need attractor ids that are comparable: identify points and twins together
(:func:`rayduff_kernels.attractors.identify` with both results), merge the job's catalogues,
relabel, then compare (:func:`sensitivity_flags`). :func:`final_state_sensitivity` does all of
it for one block (one catalogue). The same twins give one point of the uncertainty fraction
f(eps) at eps = twin_offset * sqrt(2); :func:`uncertainty_sample` runs pairs at several eps
for :func:`rayduff_kernels.basin_metrics.uncertainty_exponent`.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from scipy.spatial import cKDTree

from .attractors import identify
from .model import resolve_fields
from .options import ScanOptions
from .rhs import ROW
from .scan import (_PUBLIC, CHECK_KEYS, TANGENTS, _agreement, _check_selection, _half_step_table, _run, as_options,
                   simulate, tail_length)
from .settle import SETTLE_DISTANCE_FACTOR
from .types import SENSITIVE_FLAGS, Outcome, Regime

#: The settle stop's distance in units of the settle test's own (SETTLE_DISTANCE_FACTOR tolerances).
SETTLE_STOP = 1.0

__all__ = ["simulate_twins", "twin_kinds", "sensitivity_flags", "final_state_sensitivity", "uncertainty_sample"]


def _finish(raw: dict, shape: tuple[int, ...], resolved: np.ndarray) -> dict[str, np.ndarray]:
    raw = dict(raw)
    raw["resolved"] = resolved
    return {k: raw[k].reshape(shape + raw[k].shape[1:]) for k in _PUBLIC}


def twin_kinds(twin: str) -> tuple[str, ...]:
    """The twins each point runs for option ``twin`` (offset, half_step or both), in the order
    :func:`simulate_twins` returns them: the offset twin first."""
    return {"offset": ("offset",), "half_step": ("half_step",), "both": ("offset", "half_step")}[twin]


def simulate_twins(params: Mapping[str, object] | None = None, options: ScanOptions | Mapping | None = None, *,
                   tangents: int = 2, stop: bool = True) -> tuple[dict[str, np.ndarray], list[dict[str, np.ndarray]]]:
    """:func:`rayduff_kernels.simulate` of ``params`` and of each point's twins
    (``options.twin``: an offset twin; a half-step twin; or both). Returns ``(points, twins)``:
    simulate's outputs for the points (bit-identical to ``simulate(params, options)``: the
    points run first, alone, as simulate runs them) and a list of the twins' (one per kind,
    offset first; their ``resolved`` is -1, not checked; ``stopped`` (bool) below).

    Early stop (``stop``, default; duration adaptive only): the twins run after the points,
    each with its point's outcome as target. A twin of a periodic point (the points
    :func:`rayduff_kernels.attractors.identify` puts in a cycle's cells) stops as soon as its
    strobe state is within ``cycle_tol`` in x and in v of a point of its point's cycle (after
    any period of its transient or window; or when it settles by recurrence on a cycle of that
    period within the settle distance, 100 ``periodic_tol`` (1 + size), of it): both are then
    in touching cells of one attractor, the answer identify would give. A stopped twin's
    outputs are its point's (:data:`POINT_OUTCOME_KEYS`), so it gets its point's id and is not
    sensitive; ``periods_run`` is its own. Such a twin also settles by recurrence only (no
    stationarity test, like a point whose window found a focus): a twin that never reaches a
    cycle is unsettled after ``max_transient_periods`` instead of aperiodic; either way it
    differs from its periodic point (flagged). The twin of a point that did not reach a cycle
    (escaped or unsettled) takes as its target the cycle of the nearest periodic point (in x0,
    v0) whose other parameters are its own (a basin's points), where no point of those
    parameters is aperiodic: a twin that stops there has that point's outcome, so it is
    flagged, as a full twin that settled on that attractor would be. ``stop=False``: every twin
    runs in full (the earlier behaviour)."""
    tangents = TANGENTS.check(tangents)
    opts = as_options(options)
    shape, table = resolve_fields(params)
    n = table.shape[1]
    pts = _run(table, opts, tangents, factor=1)
    targets = _targets(pts, opts, table) if stop else None
    twins = []
    for kind in twin_kinds(opts.twin):
        if kind == "offset":
            off = table.copy()
            off[ROW["x0"]] += opts.twin_offset
            off[ROW["v0"]] += opts.twin_offset
            tw = _run(np.ascontiguousarray(off), opts, tangents, factor=1, targets=targets)
        else:
            tw = _run(table, opts, tangents, factor=2, targets=targets)
        twins.append(_take_target_outcome(tw, pts, targets))
    resolved = np.full(n, -1, dtype=np.int8)
    sel = _check_selection(table, opts)
    if sel.any():
        fine = _half_step_table(np.ascontiguousarray(table[:, sel]), opts, tangents)
        resolved[sel] = _agreement({k: pts[k][sel] for k in CHECK_KEYS}, fine, opts)
    resolved[pts["limited"]] = 0
    out = [_finish(t, shape, np.full(n, -1, dtype=np.int8)) for t in twins]
    for o, t in zip(out, twins):
        o["stopped"] = (t["stopped"] > 0).reshape(shape)
    return _finish(pts, shape, resolved), out


#: A stopped twin's outputs that are its point's (what :func:`rayduff_kernels.attractors.identify`
#: and the flags read, and the rest of the outcome); the others (``periods_run``, ``refinement``,
#: ``steps_per_period``, ``limited``) are the twin's own, ``transient_periods`` its periods run
#: and ``window_periods`` 0 (it averaged nothing).
POINT_OUTCOME_KEYS = ("x", "v", "tail", "cycle", "lle", "lle2", "lle_stderr", "div_mean", "regime", "period",
                      "escape_time", "outcome")


def _targets(pts: Mapping[str, np.ndarray], opts: ScanOptions,
             table: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]:
    """The twins' targets (:func:`rayduff_kernels.adaptive.integrate_adaptive`): each periodic
    point's cycle (the points identify puts in a cycle's cells: regime periodic, 0 < period <=
    K, finite cycle points), within ``cycle_tol``, and its settle distance; for a point with
    none, a borrowed one (:func:`_borrowed`). The fifth array is each twin's *source*, the point
    whose cycle it targets (its outcome is the twin's where it stops), -1 for none."""
    K = tail_length(opts)
    cyc = np.ascontiguousarray(pts["cycle"], dtype=np.float64)
    per = np.asarray(pts["period"]).astype(np.int64)
    ok = (pts["regime"] == int(Regime.PERIODIC)) & (per > 0) & (per <= min(K, cyc.shape[1]))
    own = np.arange(cyc.shape[1])[None, :] < np.where(ok, per, 0)[:, None]  # (n, max_period): the cycle's points
    ok &= (np.isfinite(cyc).all(axis=-1) | ~own).all(axis=1)
    own &= ok[:, None]
    size = np.abs(np.where(own[..., None], cyc, 0.0)).max(axis=(1, 2), initial=0.0)
    source = np.where(ok, np.arange(ok.size), _borrowed(table, ok, pts["outcome"]))
    has = source >= 0
    take = np.where(has, source, 0)
    far = np.where(has, SETTLE_STOP * SETTLE_DISTANCE_FACTOR * opts.periodic_tol * (1.0 + size[take]), 0.0)
    cycle = np.ascontiguousarray(np.where(has[:, None, None], cyc[take], np.nan))
    return cycle, np.where(has, per[take], 0), float(opts.cycle_tol), far, source


def _borrowed(table: np.ndarray, ok: np.ndarray, outcome: np.ndarray) -> np.ndarray:
    """For each point without a cycle of its own (``ok`` False), the nearest point in (x0, v0)
    with one among the points whose other inputs (every field of ``table`` but x0 and v0) are
    its own, where none of those points is aperiodic; -1 elsewhere.

    DESIGN CHOICE: a twin with a target settles by recurrence only, so one that reached an
    aperiodic attractor would read unsettled, not aperiodic: no target where the points of
    those inputs found an aperiodic attractor. Nearest, because the twin of a point at a basin
    boundary goes, if it does not escape, most likely where its neighbours went; on Fig. 15's
    basin (one attractor) the twins of escaped points that do not escape (a quarter of the
    escaped points) ran 2.3x their points' periods before."""
    out = np.full(ok.shape, -1, dtype=np.int64)
    if ok.all() or not ok.any():
        return out
    rest = np.delete(table, [ROW["x0"], ROW["v0"]], axis=0)
    _, group = np.unique(rest.T, axis=0, return_inverse=True)
    group = group.ravel()
    n_groups = int(group.max()) + 1
    with_cycle = np.bincount(group, weights=ok, minlength=n_groups) > 0
    aperiodic = np.bincount(group, weights=outcome == int(Outcome.APERIODIC), minlength=n_groups) > 0
    xy = table[[ROW["x0"], ROW["v0"]]].T
    for g in np.flatnonzero(with_cycle & ~aperiodic & (np.bincount(group, weights=~ok, minlength=n_groups) > 0)):
        members = group == g
        donors = np.flatnonzero(members & ok)
        takers = np.flatnonzero(members & ~ok)
        _, nearest = cKDTree(xy[donors]).query(xy[takers])
        out[takers] = donors[nearest]
    return out


def _take_target_outcome(tw: dict, pts: Mapping[str, np.ndarray], targets) -> dict:
    """A twin run's outputs, where it stopped at its target's cycle given the outcome of the
    point whose cycle that is (:data:`POINT_OUTCOME_KEYS`; its own point's, or a borrowed one's)."""
    hit = tw["stopped"] > 0
    if hit.any():
        src = targets[4][hit]
        for k in POINT_OUTCOME_KEYS:
            tw[k] = tw[k].copy()
            tw[k][hit] = pts[k][src]
        tw["transient_periods"] = tw["transient_periods"].copy()
        tw["transient_periods"][hit] = tw["periods_run"][hit]
        tw["window_periods"] = tw["window_periods"].copy()
        tw["window_periods"][hit] = 0
    return tw


def sensitivity_flags(point_ids: np.ndarray, *twin_ids: np.ndarray) -> np.ndarray:
    """The ``sensitive`` flag (int8, :data:`SENSITIVE_FLAGS`): 1 where a point and any of its
    twins have different outcomes (attractor ids, escape -1 or unsettled -2, comparable: from
    one merged catalogue), else 0."""
    p = np.asarray(point_ids)
    out = np.zeros(p.shape, dtype=bool)
    for t in twin_ids:
        out |= p != np.asarray(t)
    return out.astype(np.int8)


def final_state_sensitivity(params: Mapping[str, object] | None = None, options: ScanOptions | Mapping | None = None,
                            *, tangents: int = 2, stop: bool = True) -> dict[str, object]:
    """One block's points, their twins, their attractors and the sensitivity flag.

    Returns ``points`` and ``twins`` (simulate's outputs; a list, one per twin kind),
    ``attractor`` and ``twin_attractor`` (int64 local ids, the points' shape; the latter a
    list), ``sensitive`` (int8) and ``catalogue`` (the block's catalogue, points counted,
    twins' cells included). For a job cut into blocks, merge the catalogues
    (:func:`rayduff_kernels.attractors.merge`), relabel the id arrays and compare them again:
    two local attractors of a block may be one globally."""
    opts = as_options(options)
    pts, tws = simulate_twins(params, opts, tangents=tangents, stop=stop)
    ids, cat = identify([pts, *tws], opts, counted=[True] + [False] * len(tws))
    return {"points": pts, "twins": tws, "attractor": ids[0], "twin_attractor": ids[1:],
            "sensitive": sensitivity_flags(ids[0], *ids[1:]), "catalogue": cat}


def uncertainty_sample(params: Mapping[str, object] | None, options: ScanOptions | Mapping | None,
                       lo: tuple[float, float], hi: tuple[float, float], eps, n_pairs: int, *, seed: int = 0,
                       tangents: int = 2) -> dict[str, np.ndarray]:
    """Perturbed pairs over the (x0, v0) rectangle ``lo`` .. ``hi`` at fixed ``params``: for each
    eps, ``n_pairs`` uniform random initial states and twins at distance eps in a random
    direction; all run in one call and identified together. Returns ``eps``, ``n_uncertain``
    (pairs reaching different outcomes), ``n_pairs`` (for
    :func:`rayduff_kernels.basin_metrics.uncertainty_exponent`), and the ``catalogue``."""
    opts = as_options(options).replace(check="none")
    rng = np.random.default_rng(seed)
    eps = np.asarray(eps, dtype=np.float64).ravel()
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    m = eps.size * n_pairs
    p = lo_a + (hi_a - lo_a) * rng.random((m, 2))
    th = 2 * math.pi * rng.random(m)
    e = np.repeat(eps, n_pairs)
    q = p + e[:, None] * np.stack([np.cos(th), np.sin(th)], axis=1)
    base = dict(params or {})
    base.pop("x0", None)
    base.pop("v0", None)

    run = simulate(dict(base, x0=np.concatenate([p[:, 0], q[:, 0]]), v0=np.concatenate([p[:, 1], q[:, 1]])), opts,
                   tangents=tangents)
    (ids,), cat = identify([run], opts)
    diff = ids[:m] != ids[m:]
    k = diff.reshape(eps.size, n_pairs).sum(axis=1)
    return {"eps": eps, "n_uncertain": k.astype(np.int64), "n_pairs": np.full(eps.size, n_pairs, dtype=np.int64),
            "catalogue": cat}
