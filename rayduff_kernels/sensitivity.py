"""Final-state sensitivity: each point's twin run, the per-point flag, and perturbed-pair sampling.

In the fractal parts of a basin the outcome itself changes under any finite error, the
integrator's included (issue 15, item 5; ../shared/notes/attractors.md). A point is flagged
*sensitive* when its twin reaches another outcome: another attractor, escape, or unsettled.
The twin (``options.twin``) is

* ``offset`` [default]: the same step, initial state (x0 + ``twin_offset``, v0 +
  ``twin_offset``) [1e-6]. It runs in the same lockstep blocks as the points (same step
  count), so it costs one more trajectory per point;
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

from .attractors import identify
from .model import resolve_fields
from .options import ScanOptions
from .rhs import ROW
from .scan import TANGENTS, _agreement, _check_selection, _half_step_table, _PUBLIC, _run, as_options, CHECK_KEYS
from .types import SENSITIVE_FLAGS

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
                   tangents: int = 2) -> tuple[dict[str, np.ndarray], list[dict[str, np.ndarray]]]:
    """:func:`rayduff_kernels.simulate` of ``params`` and of each point's twins
    (``options.twin``: an offset twin, run in the same kernel call as the points; a half-step
    twin; or both). Returns ``(points, twins)``: simulate's outputs for the points
    (bit-identical to ``simulate(params, options)``: lanes are independent) and a list of the
    twins' (one per kind, offset first; their ``resolved`` is -1, not checked)."""
    tangents = TANGENTS.check(tangents)
    opts = as_options(options)
    shape, table = resolve_fields(params)
    n = table.shape[1]
    keys = [k for k in _PUBLIC if k != "resolved"] + ["limited"]
    twins = []
    kinds = twin_kinds(opts.twin)
    if "offset" in kinds:
        off = table.copy()
        off[ROW["x0"]] += opts.twin_offset
        off[ROW["v0"]] += opts.twin_offset
        raw = _run(np.ascontiguousarray(np.concatenate([table, off], axis=1)), opts, tangents, factor=1)
        pts = {k: raw[k][:n] for k in keys}
        twins.append({k: raw[k][n:] for k in keys})
    else:
        pts = _run(table, opts, tangents, factor=1)
    if "half_step" in kinds:
        twins.append(_run(table, opts, tangents, factor=2))
    resolved = np.full(n, -1, dtype=np.int8)
    sel = _check_selection(table, opts)
    if sel.any():
        fine = _half_step_table(np.ascontiguousarray(table[:, sel]), opts, tangents)
        resolved[sel] = _agreement({k: pts[k][sel] for k in CHECK_KEYS}, fine, opts)
    resolved[pts["limited"]] = 0
    return _finish(pts, shape, resolved), [_finish(t, shape, np.full(n, -1, dtype=np.int8)) for t in twins]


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
                            *, tangents: int = 2) -> dict[str, object]:
    """One block's points, their twins, their attractors and the sensitivity flag.

    Returns ``points`` and ``twins`` (simulate's outputs; a list, one per twin kind),
    ``attractor`` and ``twin_attractor`` (int64 local ids, the points' shape; the latter a
    list), ``sensitive`` (int8) and ``catalogue`` (the block's catalogue, points counted,
    twins' cells included). For a job cut into blocks, merge the catalogues
    (:func:`rayduff_kernels.attractors.merge`), relabel the id arrays and compare them again:
    two local attractors of a block may be one globally."""
    opts = as_options(options)
    pts, tws = simulate_twins(params, opts, tangents=tangents)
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
    from .scan import simulate

    run = simulate(dict(base, x0=np.concatenate([p[:, 0], q[:, 0]]), v0=np.concatenate([p[:, 1], q[:, 1]])), opts,
                   tangents=tangents)
    (ids,), cat = identify([run], opts)
    diff = ids[:m] != ids[m:]
    k = diff.reshape(eps.size, n_pairs).sum(axis=1)
    return {"eps": eps, "n_uncertain": k.astype(np.int64), "n_pairs": np.full(eps.size, n_pairs, dtype=np.int64),
            "catalogue": cat}
