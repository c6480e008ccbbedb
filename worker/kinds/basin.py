"""Basins: the lyapunov variables over a grid of initial conditions (x0, v0)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..kind_support import plotting as P
from ..kind_support import reading as R
from .lyapunov import Lyapunov, plot_exponents

if TYPE_CHECKING:  # pragma: no cover  (annotations only: matplotlib is imported where a plot is drawn)
    import xarray as xr
    from matplotlib.figure import Figure


#: Basin plot classes: index → (name, colour).
BASIN_CLASSES = (("regular", "#9ecae1"), ("chaotic", "#67000d"), ("escaped", "#fdae6b"))


class Basin(Lyapunov):
    name = "basin"
    title = "Basins of attraction and chaoticity"
    description = (
        "The lyapunov variables (exponents, regime, period, escape) over a grid of initial conditions "
        "x0, v0 at fixed parameters; each point labelled by the attractor it reaches (`attractor`, ids the "
        "same whatever the chunking), flagged where its final-state sensitivity twin reaches another outcome "
        "(`sensitive`), with the catalogue of attractors (kind, period, strobe points, exponents, basin "
        "fraction and its standard error), basin entropy and the uncertainty exponent."
    )
    min_axes, max_axes = 2, 2
    axis_names = ("x0", "v0")
    default_axes = {
        "x0": {"start": -2.0, "stop": 2.0, "num": 101},
        "v0": {"start": -2.0, "stop": 2.0, "num": 101},
    }

    def plot(self, ds):
        """The basins of the job's attractors (its catalogue's legend, sensitive points marked),
        the initial-condition plane in three classes (regular, chaotic, escaped) beside the
        largest exponent's heat map, and when orbits escape, how soon."""
        return _plot_basin(ds)


def basin_classes(ds: xr.Dataset, dims) -> np.ndarray:
    """0 regular (periodic or quasiperiodic), 1 chaotic, 2 escaped; -1 where undetermined."""
    regime = np.asarray(ds["regime"].transpose(*dims).values)
    out = np.full(regime.shape, -1, dtype=np.int8)
    out[(regime == 1) | (regime == 2)] = 0
    out[regime == 3] = 1
    out[regime == 0] = 2
    return out


def _escape_panel(fig: Figure, ax, ds: xr.Dataset, ydim: str, xdim: str) -> None:
    """When orbits escape: how soon, in forcing periods (log colour scale; bounded cells blank)."""
    periods = P.forcing_periods(ds, ds["escape_time"].transpose(ydim, xdim))
    finite = periods[np.isfinite(periods) & (periods > 0)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (1.0, 10.0)
    if hi <= lo:
        hi = lo * 1.01 + 1e-9
    xs, ys = P.coord(ds, xdim), P.coord(ds, ydim)
    mesh = ax.pcolormesh(np.asarray(xs.values), np.asarray(ys.values),
                         np.ma.masked_invalid(np.where(periods > 0, periods, np.nan)),
                         cmap="magma_r", norm=P.LogNorm(vmin=max(lo, 1e-3), vmax=hi), shading="nearest")
    ax.set_xlabel(P.label(xs, xdim))
    ax.set_ylabel(P.label(ys, ydim))
    ax.set_title("escaped orbits: how soon (blank: bounded)", fontsize=9)
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label(str(ds['escape_time'].attrs.get('long_name', 'escape time')).split(' (')[0] + ' [forcing periods]')


def _plot_basin(ds: xr.Dataset) -> Figure:
    """Regime classes over the initial conditions beside the largest exponent."""
    dims = list(ds["lle"].dims)
    if len(dims) != 2:
        return plot_exponents(ds)
    ydim, xdim = (dims[1], dims[0]) if dims == ["x0", "v0"] else (dims[0], dims[1])
    escaped = P.escaped_mask(ds, (ydim, xdim))
    show_escape = "escape_time" in ds and escaped is not None and bool(escaped.any())
    refined_map = P.COMPUTED in ds  # a refined map: where it was computed and where inferred, too
    labelled = R.attractors(ds) is not None  # the basins of each attractor, from the job's catalogue
    ncol = 2 + show_escape + refined_map + labelled
    fig = P.Figure(figsize=(6 * ncol, 5.5 if labelled else 5), layout="constrained")
    if labelled:
        P.attractor_panel(fig, fig.add_subplot(1, ncol, 1), ds, ydim, xdim)
    left, right = fig.add_subplot(1, ncol, 1 + labelled), fig.add_subplot(1, ncol, 2 + labelled)
    xs, ys = P.coord(ds, xdim), P.coord(ds, ydim)
    classes = basin_classes(ds, (ydim, xdim))
    colours = [c for _, c in BASIN_CLASSES]
    cmap = P.ListedColormap(colours)
    norm = P.BoundaryNorm([-0.5, 0.5, 1.5, 2.5], cmap.N)
    left.pcolormesh(np.asarray(xs.values), np.asarray(ys.values), np.ma.masked_less(classes, 0),
                    cmap=cmap, norm=norm, shading="nearest")
    total = max(int((classes >= 0).sum()), 1)
    handles = [P.Patch(color=c, label=f"{name} ({100.0 * (classes == i).sum() / total:.0f} %)")
               for i, (name, c) in enumerate(BASIN_CLASSES)]
    left.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8, frameon=False,
                title="shares of the computed and inferred points" if refined_map else None, title_fontsize=8)
    left.set_xlabel(P.label(xs, xdim))
    left.set_ylabel(P.label(ys, ydim))
    left.set_title("regime", fontsize=9)
    P.heatmap(fig, right, ds, "lle", ydim, xdim)
    right.set_title(ds["lle"].attrs.get("long_name", "lle"), fontsize=9)
    if show_escape:
        _escape_panel(fig, fig.add_subplot(1, ncol, 3 + labelled), ds, ydim, xdim)
    if refined_map:
        P.known_panel(fig, fig.add_subplot(1, ncol, ncol), ds, ydim, xdim)
    P.title(fig, ds, "Basin of chaoticity", exclude=dims)
    return fig
