"""Shared by the kinds built on ``rayduff_kernels.simulate`` (bifurcation, lyapunov, basin).

A block of the grid is flattened into points and computed in sub-blocks of
:data:`SUBBLOCK_POINTS`; between sub-blocks the task asks ``should_stop()`` so a dismissed
job stops at the next boundary. The kernels treat every point on its own, so the result
does not depend on how the grid is cut.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from rayduff_kernels import LANES
from rayduff_kernels.types import REGIME_FLAGS, RESOLVED_FLAGS

from .base import ShouldStop, Variable

__all__ = ["SUBBLOCK_POINTS", "SUBBLOCK_ALIGN", "grid_points", "simulate_block", "per_point_variables"]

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


def simulate_block(
    spec, block: Mapping[str, slice], should_stop: ShouldStop, *, tangents: int, keys: tuple[str, ...]
) -> dict[str, np.ndarray] | None:
    """``simulate`` over the block's points; returns ``keys`` reshaped to the block (+ trailing dims)."""
    from rayduff_kernels import get_field, simulate, steps_per_period

    options = spec.scan_options
    shape, points = grid_points(spec, block)
    n = int(np.prod(shape)) if shape else 1
    # DESIGN CHOICE: points run in lockstep only with points of the same steps per period (a
    # function of Omega), and a short group pads its lanes; so sub-blocks are cut from the
    # points ordered by their step count, or a scan over Omega would run mostly padding.
    Omega = np.broadcast_to(points.get("Omega", spec.params.get("Omega", get_field("Omega").default)), (n,))
    order = np.argsort(steps_per_period(Omega, options), kind="stable")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for lo in range(0, n, SUBBLOCK_POINTS):
        if should_stop():
            return None
        idx = order[lo:lo + SUBBLOCK_POINTS]
        params: dict[str, Any] = dict(spec.params)
        params.update({name: values[idx] for name, values in points.items()})
        out = simulate(params, options, tangents=tangents)
        for k in keys:
            parts[k].append(np.asarray(out[k]))
    result = {}
    for k in keys:
        ordered = np.concatenate(parts[k], axis=0)
        arr = np.empty_like(ordered)
        arr[order] = ordered
        result[k] = arr.reshape(shape + arr.shape[1:])
    return result
