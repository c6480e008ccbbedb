"""A job's grid as points: the coordinates and flat indices of a block's points, and slabs of the grid.

Point indices are flat, C order over the grid's shape (the spec's axes in their order).
Functions take the :class:`~worker.spec.ScanSpec` (its ``axes``, ``params``) and a
:data:`~worker.types.Block`; nothing here imports a kind, the planner or the kernels.
"""

from __future__ import annotations

from typing import Any, Iterator, Mapping

import numpy as np

from rayduff_kernels.model import DEFAULTS

from .types import Block

__all__ = ["grid_points", "flat_indices", "point_params", "coordinates", "omegas", "slabs"]


def grid_points(spec, block: Block) -> tuple[tuple[int, ...], dict[str, np.ndarray]]:
    """The block's shape and, per axis, the flattened (C order) coordinate of every point."""
    pieces = [spec.axes[name][block[name]] for name in spec.axes]
    shape = tuple(len(p) for p in pieces)
    mesh = np.meshgrid(*pieces, indexing="ij") if pieces else []
    return shape, {name: m.reshape(-1) for name, m in zip(spec.axes, mesh)}


def flat_indices(spec, block: Block, grid_shape: tuple[int, ...]) -> np.ndarray:
    """The flat indices (C order over ``grid_shape``) of the block's points, in block C order."""
    ranges = [np.arange(block[name].start, block[name].stop) for name in spec.axes]
    if not ranges:
        return np.zeros(1, dtype=np.int64)
    mesh = np.meshgrid(*ranges, indexing="ij")
    return np.asarray(np.ravel_multi_index([m.reshape(-1) for m in mesh], grid_shape), dtype=np.int64)


def point_params(spec, block: Block, grid_shape: tuple[int, ...]) -> tuple[np.ndarray, dict[str, Any]]:
    """The block's points: their flat indices (:func:`flat_indices`) and the kernels'
    parameters (the spec's fixed ones, and each point's axis coordinates)."""
    _, points = grid_points(spec, block)
    params: dict[str, Any] = dict(spec.params)
    params.update(points)
    return flat_indices(spec, block, grid_shape), params


def coordinates(spec, indices: np.ndarray, shape: tuple[int, ...]) -> dict[str, np.ndarray]:
    """Axis name → the coordinate of each point of ``indices`` (flat, over ``shape``)."""
    multi = np.unravel_index(indices, shape) if shape else ()
    return {name: spec.axes[name][m] for name, m in zip(spec.axes, multi)}


def omegas(spec, params: Mapping[str, Any], n: int) -> np.ndarray:
    """The forcing frequency of each of ``n`` points whose parameters are ``params`` (its axis
    values, or the spec's fixed value, or the model's default): the one place that decides it."""
    return np.broadcast_to(np.asarray(params.get("Omega", spec.params.get("Omega", DEFAULTS["Omega"])),
                                      dtype=np.float64), (n,))


def slabs(spec, shape: tuple[int, ...], points: int = 1 << 17) -> Iterator[tuple[int, Block]]:
    """The grid as blocks of about ``points`` points: slabs along the first axis."""
    names = list(spec.axes)
    if not names:
        yield 0, {}
        return
    rest = int(np.prod(shape[1:], dtype=np.int64)) if len(shape) > 1 else 1
    rows = max(1, points // max(1, rest))
    for k, lo in enumerate(range(0, shape[0], rows)):
        block = {name: slice(0, n) for name, n in zip(names, shape)}
        block[names[0]] = slice(lo, min(shape[0], lo + rows))
        yield k, block
