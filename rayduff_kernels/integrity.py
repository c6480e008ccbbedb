"""Basin integrity: how safe an attractor's basin is, beyond its area (Soliman & Thompson; Lenci & Rega).

The basin fraction cannot tell a compact safe basin from a riddled one of the same area: as the
forcing grows, a basin erodes from its boundary inwards, fractal fingers first, long before
its area shrinks much. The integrity measures of engineering dynamics say how much of it is
safe (M. S. Soliman and J. M. T. Thompson, J. Sound Vib. 135, 453, 1989; S. Lenci and G. Rega,
Chaos Solitons Fractals 2003 and J. Vib. Control 2003), here on a grid of initial conditions
(x0, v0) labelled by attractor, in the plane of the Poincaré section (t = 0):

* **GIM**, the global integrity measure: the basin's area as a share of the window's (the
  basin fraction; an area, blind to erosion);
* **LIM**, the local integrity measure: the radius of the largest disc centred on the
  attractor that lies in its basin: for a periodic attractor the smallest such radius over its
  strobe points (the disc must be safe around every point of the cycle it visits);
* **IF**, the integrity factor: the radius of the largest disc anywhere in the basin (the
  compact, safe part; Lenci & Rega's measure of "integrity" proper).

Radii are in the units of the grid's coordinates (x and x' alike: the Euclidean distance in the
(x0, v0) plane, the one the cited works use). On the grid, a disc lies in the basin when no grid
point of another outcome, and no part of the window's outside, is within it; the radius is the
distance to the nearest such point less half the grid step (the boundary lies between the last
point in and the first out). Its uncertainty is the grid step, reported as ``resolution``:
a closed-form disc basin of radius R gives R within it (tests/test_integrity.py).

DESIGN CHOICE: the window's edge counts as the basin's boundary: outside the window nothing is
known, and a disc that leaves the window is not shown to be safe.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy import ndimage

__all__ = ["integrity_measures"]


def _grid_step(coord: np.ndarray, name: str) -> float:
    c = np.asarray(coord, dtype=np.float64)
    if c.ndim != 1 or c.size < 2:
        raise ValueError(f"{name}: must be a 1-D coordinate of at least 2 points")
    d = np.diff(c)
    if not np.all(d > 0) or not np.allclose(d, d[0], rtol=1e-6, atol=0.0):
        raise ValueError(f"{name}: must be increasing and evenly spaced")
    return float(d[0])


def integrity_measures(labels: np.ndarray, x: np.ndarray, y: np.ndarray, ids: Sequence[int],
                       points: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
    """GIM, LIM and IF of attractors ``ids`` on a label grid.

    ``labels`` (nx, ny) int: the outcome of each grid point (attractor id, or any other integer
    for escape and the rest); ``x`` (nx,), ``y`` (ny,) the grid's coordinates (evenly spaced,
    increasing); ``ids`` the attractors to measure and ``points`` for each an array (p, 2) of
    its strobe points (x, y) (NaN rows ignored; none: LIM NaN).

    Returns arrays over ``ids``: ``gim`` (share of the grid's points in the basin, 1), ``lim``
    and ``integrity_factor`` (radii, units of x and y; 0 for an attractor with no point in its
    basin; LIM NaN where an attractor point lies outside the window), ``if_x``, ``if_y`` (the
    centre of IF's disc: the basin point farthest inside), and ``resolution`` (the grid step,
    their uncertainty)."""
    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise ValueError("labels: must be a 2-D grid")
    hx, hy = _grid_step(x, "x"), _grid_step(y, "y")
    if lab.shape != (len(x), len(y)):
        raise ValueError(f"labels: shape {lab.shape} does not match the coordinates ({len(x)}, {len(y)})")
    if len(ids) != len(points):
        raise ValueError("points: one array of strobe points per id")
    xs, ys = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    n = len(ids)
    out = {k: np.full(n, np.nan) for k in ("gim", "lim", "integrity_factor", "if_x", "if_y")}
    h = max(hx, hy)
    for a, (i, pts) in enumerate(zip(ids, points)):
        basin = lab == i
        out["gim"][a] = basin.mean()
        if not basin.any():
            out["integrity_factor"][a] = 0.0
            out["lim"][a] = 0.0
            continue
        # distance of every basin point to the nearest point outside it, the window's outside
        # included (a frame of non-basin points one step beyond the edge)
        framed = np.pad(basin, 1, constant_values=False)
        dist = ndimage.distance_transform_edt(framed, sampling=(hx, hy))[1:-1, 1:-1]
        k = int(np.argmax(np.where(basin, dist, -1.0)))
        ix, iy = np.unravel_index(k, basin.shape)
        out["integrity_factor"][a] = max(0.0, float(dist[ix, iy]) - 0.5 * h)
        out["if_x"][a], out["if_y"][a] = xs[ix], ys[iy]
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if pts.size:
            out["lim"][a] = _lim(basin, xs, ys, hx, hy, h, pts)
    out["resolution"] = np.float64(h)
    return out


def _lim(basin: np.ndarray, xs: np.ndarray, ys: np.ndarray, hx: float, hy: float, h: float,
         pts: np.ndarray) -> float:
    """The smallest, over the attractor's points ``pts`` (m, 2), radius of a disc centred there
    in the basin (NaN where a point lies outside the window; 0 where its grid cell is not in
    the basin)."""
    lo = np.array([xs[0] - 0.5 * hx, ys[0] - 0.5 * hy])
    hi = np.array([xs[-1] + 0.5 * hx, ys[-1] + 0.5 * hy])
    if np.any(pts < lo) or np.any(pts > hi):
        return float("nan")
    ox, oy = np.nonzero(~basin)
    radius = np.inf
    for px, py in pts:
        ix = int(np.clip(np.rint((px - xs[0]) / hx), 0, xs.size - 1))
        iy = int(np.clip(np.rint((py - ys[0]) / hy), 0, ys.size - 1))
        if not basin[ix, iy]:
            return 0.0
        # the window's edge is the nearest "outside" where no other outcome is nearer
        edge = min(px - lo[0], hi[0] - px, py - lo[1], hi[1] - py) + 0.5 * h
        near = np.hypot(xs[ox] - px, ys[oy] - py).min() if ox.size else np.inf
        radius = min(radius, min(edge, near) - 0.5 * h)
    return max(0.0, float(radius))
