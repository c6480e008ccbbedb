"""Shared by the kinds built on ``rayduff_kernels.simulate`` (bifurcation, lyapunov, basin).

A block of the grid is flattened into points and computed in sub-blocks of at most
:data:`SUBBLOCK_POINTS` points of one step count each (:func:`sub_blocks`); between sub-blocks
the task asks ``should_stop()`` so a dismissed job stops at the next boundary. The kernels
treat every point on its own, so the result does not depend on how the grid is cut.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

import rayduff_kernels as rk
from rayduff_kernels import CHECK_KEYS, LANES, resolution_agreement, steps_per_period
from rayduff_kernels.types import REGIME_FLAGS, RESOLVED_FLAGS

from ..grid import flat_indices, grid_points, omegas
from .job_attractors import twin_key
from ..types import Block, FineLookup, ShouldStop
from .base import Variable

__all__ = ["SUBBLOCK_POINTS", "SUBBLOCK_ALIGN", "sub_blocks", "simulate_block", "simulate_points", "per_point_variables",
           "sample_variables", "omega_dim"]

#: Most points per kernel call: whole lockstep blocks (a partial block pads its lanes, wasting
#: work), as many as a default chunk holds (worker.chunking.DEFAULT_CHUNK_MAX).
#: DESIGN CHOICE: each call of the adaptive-duration kernels ends in a drain, its last few long
#: transients stepped alone in the narrow lane set (and the averaging set's last windows
#: part-filled), a cost per call and step count, not per point. benchmarks/scaling.py's map
#: (8 chunks of 768 points) in calls of 256 points did 1.29x the kernels' lane work on the
#: whole grid in one call (their work counters; CPU time 8.05-8.2 s against 6.4-6.6 s without
#: the check); in one call per step count of each chunk 1.16x (7.55-7.87 s). The price: a
#: dismissal waits for the call under way, up to ~2 s at the default options instead of ~0.5 s.
SUBBLOCK_POINTS = 16 * LANES

#: Chunk lengths of the simulate-based kinds are multiples of this where a dimension is cut.
SUBBLOCK_ALIGN = LANES

#: What each per-point output of ``simulate`` is stored as.
_PER_POINT = {
    "lle": ("float64", {"long_name": "largest Lyapunov exponent", "units": "1"}),
    "lle2": ("float64", {"long_name": "second Lyapunov exponent", "units": "1"}),
    "lle_stderr": ("float64", {"long_name": "standard error of the largest Lyapunov exponent", "units": "1"}),
    "div_mean": ("float64", {"long_name": "mean divergence of the flow (sum of the exponents)", "units": "1"}),
    "regime": ("int8", {"long_name": "long-time regime", **REGIME_FLAGS}),
    "period": ("int16", {"long_name": "period in forcing periods (0 unless periodic)", "units": "1"}),
    "escape_time": ("float64", {"long_name": "time the orbit escaped (NaN if bounded)", "units": "1"}),
    "resolved": ("int8", {"long_name": "half-step resolution check", **RESOLVED_FLAGS}),
}


def per_point_variables(names, grid: tuple[str, ...]) -> list[Variable]:
    return [Variable(n, grid, _PER_POINT[n][0], dict(_PER_POINT[n][1])) for n in names]


def sample_variables(grid: tuple[str, ...]) -> list[Variable]:
    dims = grid + ("sample",)
    return [
        Variable("x", dims, "float64", {"long_name": "stroboscopic displacement x(nT)", "units": "1"}),
        Variable("v", dims, "float64", {"long_name": "stroboscopic velocity x'(nT)", "units": "1"}),
    ]


def omega_dim(spec) -> str | None:
    """Omega if it is an axis of ``spec`` (the steps per period depend on it alone)."""
    return "Omega" if "Omega" in spec.axes else None


def sub_blocks(steps: np.ndarray, most: int = SUBBLOCK_POINTS) -> list[np.ndarray]:
    """The kernel calls of points whose steps per period are ``steps``: positions into
    ``steps``, each call's points of one step count (in their order), a step count's points cut
    into as few calls of at most ``most`` as it needs, of about equal length in whole lockstep
    blocks (``LANES``; a count of 1100 points at 1024: 576 + 524, not 1024 + 76, whose lanes
    would be mostly padding)."""
    steps = np.asarray(steps)
    order = np.argsort(steps, kind="stable")
    out = []
    for group in np.split(order, np.flatnonzero(np.diff(steps[order])) + 1):
        if group.size == 0:
            continue
        pieces = -(-group.size // most)
        per_call = -(-group.size // pieces)  # ceil: points per call
        size = min(most, -(-per_call // LANES) * LANES)  # rounded up to whole lockstep blocks
        out.extend(group[lo:lo + size] for lo in range(0, group.size, size))
    return out


def simulate_points(
    spec, points: dict[str, np.ndarray], n: int, should_stop: ShouldStop, *, tangents: int, keys: tuple[str, ...],
    options=None, twin_keys: tuple[str, ...] = (),
) -> dict[str, np.ndarray] | None:
    """``simulate`` at ``n`` points whose axis coordinates are ``points`` (axis name → 1-D
    array), the spec's fixed parameters elsewhere; returns ``keys``, each (n, ...) in the
    points' order, or None if stopped. ``options``: the kernels' options (default the spec's,
    its half-step check included). With ``twin_keys`` every point also runs its final-state
    sensitivity twins (``rayduff_kernels.simulate_twins``, ``options.twin``; the points' own
    outputs bit-identical to ``simulate``'s), returned as
    :func:`worker.kind_support.job_attractors.twin_key` (i, key)."""
    options = spec.scan_options if options is None else options
    # DESIGN CHOICE: points run in lockstep only with points of the same steps per period (a
    # function of Omega), and a short group pads its lanes; so sub-blocks are cut from the
    # points ordered by their step count, or a scan over Omega would run mostly padding.
    calls = sub_blocks(steps_per_period(omegas(spec, points, n), options))
    order = np.concatenate(calls) if calls else np.zeros(0, dtype=np.int64)
    names = tuple(keys) + _twin_names(options, twin_keys)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in names}
    for idx in calls:
        if should_stop():
            return None
        params: dict[str, Any] = dict(spec.params)
        params.update({name: values[idx] for name, values in points.items()})
        if twin_keys:
            out, twin_out = rk.simulate_twins(params, options, tangents=tangents)
            out = dict(out, **{twin_key(i, k): t[k] for i, t in enumerate(twin_out) for k in twin_keys})
        else:
            out = rk.simulate(params, options, tangents=tangents)  # looked up per call: tests count the calls
        for k in names:
            parts[k].append(np.asarray(out[k]))
    flat = {}
    for k in names:
        ordered = np.concatenate(parts[k], axis=0)
        arr = np.empty_like(ordered)
        arr[order] = ordered
        flat[k] = arr
    return flat


def _twin_names(options, twin_keys: tuple[str, ...]) -> tuple[str, ...]:
    """The names :func:`simulate_points` returns the twins' ``twin_keys`` under (none without)."""
    return tuple(twin_key(i, k) for i in range(len(rk.twin_kinds(options.twin))) for k in twin_keys)


def simulate_block(
    spec, block: Block, should_stop: ShouldStop, *, tangents: int, keys: tuple[str, ...],
    fine: FineLookup | None = None, twin_keys: tuple[str, ...] = (),
) -> dict[str, np.ndarray] | None:
    """``simulate`` over the block's points; returns ``keys`` reshaped to the block (+ trailing dims).

    With ``fine`` (a job whose check runs as check tasks, :mod:`worker.checks`) the kernels run
    without their own check and ``resolved`` comes from comparing with the check tasks' outcomes.
    ``twin_keys``: the points' sensitivity twins run too (:func:`simulate_points`)."""
    options = spec.scan_options
    run_options = replace(options, check="none") if fine is not None else options
    wanted = tuple(dict.fromkeys(keys + (CHECK_KEYS if fine is not None else ())))
    shape, points = grid_points(spec, block)
    n = int(np.prod(shape)) if shape else 1
    flat = simulate_points(spec, points, n, should_stop, tangents=tangents, keys=wanted, options=run_options,
                           twin_keys=twin_keys)
    if flat is None:
        return None
    if fine is not None:
        hit, outcome = fine(flat_indices(spec, block, tuple(len(a) for a in spec.axes.values())))
        if hit.any():
            ok = resolution_agreement({k: flat[k][hit] for k in CHECK_KEYS}, outcome, options)
            res = flat["resolved"]
            res[hit] = np.where(res[hit] == 0, 0, ok)  # 0 where the accuracy bound was not met stays 0
    out = tuple(keys) + _twin_names(options, twin_keys)
    return {k: flat[k].reshape(shape + flat[k].shape[1:]) for k in out}
