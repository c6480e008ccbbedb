"""The nested lattices of a refined 2-D map: which points each level computes, which it infers, and from which cell.

A refined map of ``levels`` levels has a lattice per level along each axis: level k takes every
``s_k``-th index, ``s_k = 2**(levels - 1 - k)`` (level 0 the coarsest, the last level every
index), and the axis's last index, so the *cells* of a level (the rectangles between
neighbouring lattice points of both axes) cover the grid. Each lattice holds the coarser ones.

A level ``k >= 1`` decides the cells of level ``k - 1`` from their lattice points, which are all
known by then (computed or inferred):

* a cell is *uniform* when the 16 lattice points of its stencil (its 4 corners and the lattice
  points around them, one cell further along each axis, clipped at the grid's edge) agree in
  every variable that decides refinement (:class:`Decider`: equal, or within a tolerance);
* a point not yet known is *inferred* when every cell whose closure holds it is uniform (the
  cells never change once a point is known), *computed* when it lies on level k's lattice and
  one of those cells is not uniform, and otherwise left for a finer level.

So once level k is done every point of its lattice is known, a uniform cell is never refined
again (the stopping rule), and the last level leaves no point unknown.

DESIGN CHOICE: the stencil reaches one cell beyond the corners ("the corners and the
neighbours"): a boundary that enters a cell across one edge and leaves across the same edge
changes none of its corners, but it changes a corner of the neighbouring cell it came from, so
the cell is refined with it. Corners alone missed exactly such thin tongues of one regime in
another (a boundary that is a tongue narrower than a cell). The price is a band three cells
wide refined along every boundary instead of one.

Everything here is numpy on index ranges; nothing reads a store or runs a kernel.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

__all__ = ["Decider", "strides", "lattice", "on_lattice", "point_levels", "window", "uniform_cells", "LevelStep"]


@dataclass(frozen=True)
class Decider:
    """A variable that decides refinement: neighbouring points differ when its values are not
    equal, or (``tolerance``: the name of the option holding it, times ``scale``) differ by more
    than that. A stencil holding any of the values ``never`` is never uniform (values whose
    points cannot be compared from single points: an aperiodic orbit's attractor)."""

    variable: str
    tolerance: str | None = None
    scale: float = 1.0
    never: tuple[float, ...] = ()


def strides(levels: int) -> tuple[int, ...]:
    """The lattice stride of each level, coarsest first: ``2**(levels-1), ..., 2, 1``."""
    return tuple(1 << (levels - 1 - k) for k in range(levels))


def lattice(n: int, stride: int) -> np.ndarray:
    """The lattice of an axis of ``n`` points at ``stride``: indices 0, stride, 2*stride, ... and n - 1."""
    idx = np.arange(0, n, stride, dtype=np.int64)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def on_lattice(indices: np.ndarray, n: int, stride: int) -> np.ndarray:
    """Whether each of ``indices`` (of an axis of ``n`` points) lies on the lattice of ``stride``."""
    indices = np.asarray(indices)
    return (indices % stride == 0) | (indices == n - 1)


def point_levels(n: int, levels: int) -> np.ndarray:
    """For each index of an axis of ``n`` points, the first level whose lattice holds it (int8)."""
    out = np.full(n, levels - 1, dtype=np.int8)
    idx = np.arange(n)
    for k, s in reversed(list(enumerate(strides(levels)))):
        out[on_lattice(idx, n, s)] = k
    return out


def window(lo: int, hi: int, n: int, stride: int) -> tuple[int, int]:
    """The index range ``[start, stop)`` that a level deciding cells of ``stride`` reads to
    decide the points ``lo .. hi - 1`` of an axis of ``n`` points: the cells that hold them and
    their stencils reach at most two lattice gaps (each at most ``stride``) beyond them."""
    return max(0, lo - 2 * stride), min(n, hi + 2 * stride)


def uniform_cells(values: Mapping[str, np.ndarray], tolerances: Mapping[str, float],
                  never: Mapping[str, tuple[float, ...]] | None = None) -> np.ndarray:
    """Which cells of a lattice are uniform: ``values`` maps each deciding variable to its
    values at the lattice points, shape (na, nb) (na, nb >= 2); ``tolerances`` its tolerance
    (0: must be equal). Returns bool (na - 1, nb - 1): cell (i, j), between lattice points i, i+1
    and j, j+1, is uniform when its stencil, lattice points i-1 .. i+2 x j-1 .. j+2 clipped at
    the edges, agrees in every variable: the largest and smallest value differ by at most the
    tolerance, and a missing value (NaN: an escaped orbit's exponent) agrees only with missing;
    ``never`` (optional) maps a variable to values that make every stencil holding one non-uniform."""
    out = None
    for name, vals in values.items():
        a = np.asarray(vals, dtype=np.float64)
        # clipping the stencil at the edge = repeating the edge's values (they change no extreme)
        padded = np.pad(a, 1, mode="edge")
        stencils = np.lib.stride_tricks.sliding_window_view(padded, (4, 4))
        missing = np.isnan(stencils)
        none_missing = ~missing.any(axis=(-2, -1))
        all_missing = missing.all(axis=(-2, -1))
        filled = np.where(missing, 0.0, stencils)
        spread = filled.max(axis=(-2, -1)) - filled.min(axis=(-2, -1))
        ok = all_missing | (none_missing & (spread <= float(tolerances.get(name, 0.0))))
        banned = tuple((never or {}).get(name, ()))
        if banned:
            ok &= ~np.isin(stencils, banned).any(axis=(-2, -1))
        out = ok if out is None else out & ok
    if out is None:
        raise ValueError("uniform_cells: no deciding variable")
    return out


@dataclass(frozen=True)
class _Axis:
    """One axis of a level step: the lattice inside the window, and per target index the cells
    holding it (left and right of a lattice point) and its place in its cell."""

    lattice: np.ndarray  # window positions of the lattice points, ascending
    left: np.ndarray  # per target index: the cell (lattice position) on its lower side
    right: np.ndarray  # ... on its upper side (the same cell for an index between lattice points)
    weight: np.ndarray  # its place in the cell ``right``: 0 at the cell's lower corner, 1 at its upper
    on_coarse: np.ndarray  # on the lattice being decided
    on_fine: np.ndarray  # on the lattice this level computes


def _axis(n: int, wlo: int, whi: int, lo: int, hi: int, stride: int) -> _Axis:
    lat = lattice(n, stride)
    lat = lat[(lat >= wlo) & (lat < whi)]
    if lat.size < 2 or lat[0] > lo or lat[-1] < hi - 1:
        raise ValueError(f"window [{wlo}, {whi}) does not hold the cells of [{lo}, {hi}) at stride {stride}")
    idx = np.arange(lo, hi)
    pos = np.searchsorted(lat, idx, side="right") - 1  # the lattice point at or below each index
    on = lat[pos] == idx
    right = np.minimum(pos, lat.size - 2)
    left = np.where(on & (pos > 0), pos - 1, right)
    span = (lat[right + 1] - lat[right]).astype(np.float64)
    weight = (idx - lat[right]) / span
    return _Axis(lat - wlo, left, right, weight, on, on_lattice(idx, n, max(1, stride // 2)))


class LevelStep:
    """One level's decisions over a target block of the grid (a chunk), from a window around it.

    ``shape``: the grid's shape (na, nb); ``target``: the block's index ranges per axis
    ``((lo, hi), (lo, hi))``; ``stride``: the lattice of the cells being decided (the previous
    level's); ``start``: the window's first index per axis (the arrays given later are the
    window's). Point arrays of the target are (hi_a - lo_a, hi_b - lo_b), C order."""

    def __init__(self, shape: tuple[int, int], target, stride: int, window_range):
        (alo, ahi), (blo, bhi) = target
        (wa0, wa1), (wb0, wb1) = window_range
        self.stride = stride
        self.start = (wa0, wb0)  # the window's first grid index per axis
        self.target_start = (alo, blo)
        self.offset = (alo - wa0, blo - wb0)
        self.size = (ahi - alo, bhi - blo)
        self.a = _axis(shape[0], wa0, wa1, alo, ahi, stride)
        self.b = _axis(shape[1], wb0, wb1, blo, bhi, stride)

    def lattice_values(self, window_values: np.ndarray) -> np.ndarray:
        """A window array's values at the lattice points being decided, (na, nb)."""
        return np.asarray(window_values)[np.ix_(self.a.lattice, self.b.lattice)]

    def target(self, window_values: np.ndarray) -> np.ndarray:
        """A window array's values over the target block (a copy)."""
        (oa, ob), (na, nb) = self.offset, self.size
        return np.array(np.asarray(window_values)[oa:oa + na, ob:ob + nb])

    def decide(self, uniform: np.ndarray, unknown: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(compute, infer) masks over the target from the cells' uniformity (:func:`uniform_cells`
        on :meth:`lattice_values`) and the target's points not yet known."""
        a, b = self.a, self.b
        every = (uniform[np.ix_(a.left, b.left)] & uniform[np.ix_(a.left, b.right)]
                 & uniform[np.ix_(a.right, b.left)] & uniform[np.ix_(a.right, b.right)])
        coarse = a.on_coarse[:, None] & b.on_coarse[None, :]
        if (unknown & coarse).any():
            raise RuntimeError("a lattice point of the level being decided is not known: its level did not run first")
        fine = a.on_fine[:, None] & b.on_fine[None, :]
        return unknown & fine & ~every, unknown & every

    def cells_of(self, where: np.ndarray) -> np.ndarray:
        """The decided lattice's cells (bool (na - 1, nb - 1), window lattice indices) in or on
        which lie the target's points ``where``: each point's cells left and right of it."""
        a, b = self.a, self.b
        cells = np.zeros((a.lattice.size - 1, b.lattice.size - 1), dtype=bool)
        ia, ib = np.nonzero(where)
        for ca in (a.left[ia], a.right[ia]):
            for cb in (b.left[ib], b.right[ib]):
                cells[ca, cb] = True
        return cells

    def cell_centres(self, ci: np.ndarray, cj: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The grid indices (a, b) of cells ``ci``, ``cj``'s centres (midway between their
        corners) and whether the cell has one on this level's lattice: a full cell (the decided
        stride on both axes; the grid's last, shorter cells have none, their points are decided
        by their corners and neighbours alone)."""
        la = self.a.lattice + self.start[0]
        lb = self.b.lattice + self.start[1]
        ga, gb = la[ci] + self.stride // 2, lb[cj] + self.stride // 2
        full = (la[ci + 1] - la[ci] == self.stride) & (lb[cj + 1] - lb[cj] == self.stride) & (self.stride >= 2)
        return ga, gb, full

    def at_grid(self, ga: np.ndarray, gb: np.ndarray) -> np.ndarray:
        """A mask over the target of the grid points (ga, gb) that lie in it."""
        (oa, ob), (na, nb) = self.target_start, self.size
        mask = np.zeros((na, nb), dtype=bool)
        ia, ib = np.asarray(ga) - oa, np.asarray(gb) - ob
        keep = (ia >= 0) & (ia < na) & (ib >= 0) & (ib < nb)
        mask[ia[keep], ib[keep]] = True
        return mask

    def in_cells(self, cells: np.ndarray) -> np.ndarray:
        """The target's points in or on ``cells`` (bool (na - 1, nb - 1)): every point one of
        whose cells (left or right of it on each axis) is one of them."""
        a, b = self.a, self.b
        return (cells[np.ix_(a.left, b.left)] | cells[np.ix_(a.left, b.right)]
                | cells[np.ix_(a.right, b.left)] | cells[np.ix_(a.right, b.right)])

    def interpolate(self, lattice_values: np.ndarray, where: np.ndarray) -> np.ndarray:
        """Bilinear interpolation over each point's cell of ``lattice_values`` (na, nb), at the
        target's points ``where`` (bool mask); 1-D, in the mask's C order. A corner of weight 0
        adds nothing (not even a NaN)."""
        ia, ib = np.nonzero(where)
        ca, cb = self.a.right[ia], self.b.right[ib]
        wa, wb = self.a.weight[ia], self.b.weight[ib]
        v = np.asarray(lattice_values, dtype=np.float64)
        total = np.zeros(ia.shape)
        for da, fa in ((0, 1.0 - wa), (1, wa)):
            for db, fb in ((0, 1.0 - wb), (1, wb)):
                f = fa * fb
                total = total + np.where(f == 0.0, 0.0, f * v[ca + da, cb + db])
        return total

    def corner(self, lattice_values: np.ndarray, where: np.ndarray) -> np.ndarray:
        """The value at the lower corner of each point's cell (for variables a uniform cell holds
        equal at every corner); 1-D, in the mask's C order."""
        ia, ib = np.nonzero(where)
        return np.asarray(lattice_values)[self.a.right[ia], self.b.right[ib]]
