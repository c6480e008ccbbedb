"""Shared by the kinds built on ``rayduff_kernels.simulate`` (bifurcation, lyapunov, basin).

A block of the grid is flattened into points and computed in sub-blocks of
:data:`SUBBLOCK_POINTS`; between sub-blocks the task asks ``should_stop()`` so a dismissed
job stops at the next boundary. The kernels treat every point on its own, so the result
does not depend on how the grid is cut.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Mapping

import numpy as np

from rayduff_kernels import LANES
from rayduff_kernels.types import REGIME_FLAGS, RESOLVED_FLAGS

from .base import ShouldStop, Variable

__all__ = ["SUBBLOCK_POINTS", "SUBBLOCK_ALIGN", "grid_points", "flat_indices", "point_params", "simulate_block", "per_point_variables",
           "FineLookup", "omega_dim"]

#: Points per kernel call: whole lockstep blocks (a partial block pads its lanes, wasting work),
#: and small enough that a dismissal is honoured within a fraction of a second.
SUBBLOCK_POINTS = 4 * LANES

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


def grid_points(spec, block: Mapping[str, slice]) -> tuple[tuple[int, ...], dict[str, np.ndarray]]:
    """The block's shape and, per axis, the flattened (C order) coordinate of every point."""
    pieces = [spec.axes[name][block[name]] for name in spec.axes]
    shape = tuple(len(p) for p in pieces)
    mesh = np.meshgrid(*pieces, indexing="ij") if pieces else []
    return shape, {name: m.reshape(-1) for name, m in zip(spec.axes, mesh)}


def flat_indices(spec, block: Mapping[str, slice], grid_shape: tuple[int, ...]) -> np.ndarray:
    """The flat indices (C order over ``grid_shape``) of the block's points, in block C order."""
    ranges = [np.arange(block[name].start, block[name].stop) for name in spec.axes]
    if not ranges:
        return np.zeros(1, dtype=np.int64)
    mesh = np.meshgrid(*ranges, indexing="ij")
    return np.asarray(np.ravel_multi_index([m.reshape(-1) for m in mesh], grid_shape), dtype=np.int64)


def point_params(spec, block: Mapping[str, slice], grid_shape: tuple[int, ...]) -> tuple[np.ndarray, dict[str, Any]]:
    """The block's points: their flat indices (:func:`flat_indices`) and the kernels'
    parameters (the spec's fixed ones, and each point's axis coordinates)."""
    _, points = grid_points(spec, block)
    params: dict[str, Any] = dict(spec.params)
    params.update(points)
    return flat_indices(spec, block, grid_shape), params


def omega_dim(spec) -> str | None:
    """Omega if it is an axis of ``spec`` (the steps per period depend on it alone)."""
    return "Omega" if "Omega" in spec.axes else None


#: Looks up the half-step outcomes of a block's checked points (see :mod:`worker.checks`):
#: flat point indices → (checked mask, half-step outcomes of the checked ones).
FineLookup = Callable[[np.ndarray], tuple[np.ndarray, dict]]


def simulate_block(
    spec, block: Mapping[str, slice], should_stop: ShouldStop, *, tangents: int, keys: tuple[str, ...],
    fine: FineLookup | None = None,
) -> dict[str, np.ndarray] | None:
    """``simulate`` over the block's points; returns ``keys`` reshaped to the block (+ trailing dims).

    With ``fine`` (a job whose check runs as check tasks, :mod:`worker.checks`) the kernels run
    without their own check and ``resolved`` comes from comparing with the check tasks' outcomes."""
    from rayduff_kernels import CHECK_KEYS, get_field, resolution_agreement, simulate, steps_per_period

    options = spec.scan_options
    run_options = replace(options, check="none") if fine is not None else options
    wanted = tuple(dict.fromkeys(keys + (CHECK_KEYS if fine is not None else ())))
    shape, points = grid_points(spec, block)
    n = int(np.prod(shape)) if shape else 1
    # DESIGN CHOICE: points run in lockstep only with points of the same steps per period (a
    # function of Omega), and a short group pads its lanes; so sub-blocks are cut from the
    # points ordered by their step count, or a scan over Omega would run mostly padding.
    Omega = np.broadcast_to(points.get("Omega", spec.params.get("Omega", get_field("Omega").default)), (n,))
    order = np.argsort(steps_per_period(Omega, options), kind="stable")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in wanted}
    for lo in range(0, n, SUBBLOCK_POINTS):
        if should_stop():
            return None
        idx = order[lo:lo + SUBBLOCK_POINTS]
        params: dict[str, Any] = dict(spec.params)
        params.update({name: values[idx] for name, values in points.items()})
        out = simulate(params, run_options, tangents=tangents)
        for k in wanted:
            parts[k].append(np.asarray(out[k]))
    flat = {}
    for k in wanted:
        ordered = np.concatenate(parts[k], axis=0)
        arr = np.empty_like(ordered)
        arr[order] = ordered
        flat[k] = arr
    if fine is not None:
        hit, outcome = fine(flat_indices(spec, block, tuple(len(a) for a in spec.axes.values())))
        if hit.any():
            ok = resolution_agreement({k: flat[k][hit] for k in CHECK_KEYS}, outcome, options)
            res = flat["resolved"]
            res[hit] = np.where(res[hit] == 0, 0, ok)  # 0 where the accuracy bound was not met stays 0
    return {k: flat[k].reshape(shape + flat[k].shape[1:]) for k in keys}
