"""Bifurcation diagram: stroboscopic samples x(nT), v(nT) and the largest exponent over 1–2 axes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rayduff_kernels.options import ScanOptions

from ..kind_support import branches as B
from ..kind_support import plotting as P
from ..kind_support import reading as R
from ..kind_support.base import Kind
from ..kind_support.simulation import SUBBLOCK_ALIGN, omega_dim, per_point_variables, sample_variables, simulate_block

if TYPE_CHECKING:  # pragma: no cover  (annotations only: matplotlib is imported where a plot is drawn)
    import xarray as xr
    from matplotlib.figure import Figure


_PER_POINT = ("lle", "regime", "period", "escape_time", "resolved")


class Bifurcation(Kind):
    name = "bifurcation"
    title = "Bifurcation diagram"
    description = (
        "Stroboscopic samples x(nT), v(nT) after the transient, with the largest Lyapunov exponent and "
        "the regime, over one (or two) scanned parameters."
    )
    min_axes, max_axes = 1, 2
    marker = "regime"
    scan_options = {name: None for name in ScanOptions.describe()}
    #: chunks are cut in whole lockstep blocks of the kernels
    align = SUBBLOCK_ALIGN
    resolution_check = True
    tangents = 1
    #: a continuation job's branches (their strobe points x(kT)) drawn over the diagram
    overlay_kinds = ("continuation",)

    def step_dim(self, spec):
        return omega_dim(spec)

    def adjust_defaults(self, resolved, given):
        # samples defaults to at most the recorded window, so changing `periods` alone is enough
        if "samples" not in given:
            resolved["samples"] = min(resolved["samples"], resolved["periods"])

    def trailing_dims(self, spec):
        return {"sample": spec.options["samples"]}

    def variables(self, spec):
        grid = tuple(spec.axes)
        return sample_variables(grid) + per_point_variables(_PER_POINT, grid)

    def compute_block(self, spec, block, should_stop, fine=None):
        return simulate_block(spec, block, should_stop, tangents=self.tangents, keys=("x", "v") + _PER_POINT, fine=fine)

    def overlay_axes(self, ds):
        return ([d for d in ds["x"].dims if d != "sample"][0],)

    def plot(self, ds, overlay=None):
        """Stroboscopic x over the parameter (upper frame) and the largest exponent below it on the
        same axis (the paper's layout); escaped points marked along the axis and counted.
        ``overlay``: a continuation job's orbits (every strobe point x(kT) of each, stable solid,
        unstable dashed, bifurcations marked) over the upper frame."""
        return _plot_bifurcation(ds, overlay)

    def findings(self, ds, overlay=None):
        """What the diagram shows, in words: the values that escape, are chaotic or periodic (periods)."""
        dim = [d for d in ds["x"].dims if d != "sample"][0]
        x = ds[dim].values
        regime = ds["regime"].values
        lle = ds["lle"].values
        n = len(x)
        names = {0: "escaped", 1: "periodic", 2: "quasiperiodic", 3: "chaotic"}
        counts = {names[k]: int((regime == k).sum()) for k in names}
        text = [f"Of {n} values of {dim}: " + ", ".join(f"{v} {k}" for k, v in counts.items()) + "."]
        disagree = []
        if counts["escaped"]:
            first = x[regime == 0].min()
            text.append(f"**The orbit from (1, 1) escapes to infinity** for {dim} in {R.runs(x, regime == 0)} "
                        f"(first at {dim} = {first:.3g}){R.escape_times(ds)}.")
            disagree.append(f"escape to infinity for {dim} in {R.runs(x, regime == 0)}, where the paper draws bounded motion")
        if counts["chaotic"]:
            k = np.nanargmax(np.where(regime == 3, lle, np.nan))
            text.append(f"Chaotic (largest exponent > threshold) for {dim} in {R.runs(x, regime == 3)}; largest "
                        f"exponent {lle[k]:.3g} at {dim} = {x[k]:.3g}.")
        else:
            text.append("No chaotic value found.")
        if counts["periodic"]:
            per = ds["period"].values
            ps = sorted({int(p) for p in per[regime == 1]})
            text.append(f"Periodic for {dim} in {R.runs(x, regime == 1)} (periods {', '.join(map(str, ps))}).")
        return " ".join(text), disagree



def _plot_bifurcation(ds: xr.Dataset, overlay: xr.Dataset | None = None) -> Figure:
    """Stroboscopic x over the parameter (upper) and the largest exponent (lower)."""
    xdims = [d for d in ds["x"].dims if d != "sample"]
    main = xdims[0]
    others = xdims[1:]
    cases = P.cases(ds, others)
    n = len(cases)
    fig = P.Figure(figsize=(9, 3.6 * n + 0.8), layout="constrained")
    gs = fig.add_gridspec(2 * n, 1, height_ratios=[2, 1] * n)
    xs = P.coord(ds, main)
    xv = np.asarray(xs.values, dtype=float)
    for i, (sel, sel_text) in enumerate(cases):
        sub = ds.isel(sel) if sel else ds
        top = fig.add_subplot(gs[2 * i])
        bottom = fig.add_subplot(gs[2 * i + 1], sharex=top)
        x = np.asarray(sub["x"].transpose(main, "sample").values, dtype=float)
        xx = np.broadcast_to(xv[:, None], x.shape)
        ok = np.isfinite(x)
        top.plot(xx[ok], x[ok], linestyle="none", marker=".", markersize=1.0, color="k", alpha=0.6, rasterized=True)
        top.set_ylabel(P.wrap(P.label(ds["x"], "x")), fontsize=8)
        escaped = P.escaped_mask(sub, (main,))
        if escaped is None:
            escaped = ~np.isfinite(x).any(axis=1)
        P.mark_escaped(top, xv, escaped)
        if escaped.any():
            top.legend(loc="upper left", fontsize=7, framealpha=0.8)
        if escaped.all():
            top.text(0.5, 0.5, "every orbit escaped to infinity", transform=top.transAxes, ha="center",
                     va="center", color=P.ESCAPED_COLOR, fontsize=11)
        if overlay is not None:
            views = B.fitting(ds.isel(sel) if sel else ds, B.branches(overlay))
            P.draw_branches(top, views, "x", lambda b: f"C{(b + 1) % 10}", style="overlay")
            P.add_legend(top, P.overlay_legend(overlay.attrs.get("job_id")), loc="upper right", fontsize=6,
                       framealpha=0.8)
        if sel_text:
            top.set_title(sel_text, fontsize=9)
        top.tick_params(labelbottom=False)
        lle = np.asarray(sub["lle"].transpose(main).values, dtype=float)
        bottom.axhline(0.0, color="0.6", lw=0.8, ls="--")
        bottom.plot(xv, lle, color="C0", lw=0.9, marker=".", markersize=3 if xv.size < 200 else 1.5)
        P.mark_escaped(bottom, xv, escaped, label_it=False)
        bottom.set_ylabel(P.wrap(P.label(ds["lle"], "lle"), 20), fontsize=8)
        bottom.set_xlabel(P.label(xs, main))
        bottom.set_xlim(xv.min() if xv.size else 0, xv.max() if xv.size else 1)
    P.title(fig, ds, "Bifurcation diagram and largest Lyapunov exponent", exclude=xdims)
    return fig
