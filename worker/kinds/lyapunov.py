"""Lyapunov curve or map: exponents, regime, period and escape over one or two parameters."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rayduff_kernels.options import ScanOptions

from ..grid import coordinates
from ..kind_support import branches as B
from ..kind_support import job_attractors as JA
from ..kind_support import plotting as P
from ..kind_support import reading as R
from ..kind_support.base import Decider, Kind, Variable
from ..kind_support.simulation import SUBBLOCK_ALIGN, omega_dim, per_point_variables, simulate_block, simulate_points
from ..refinement import COMPUTED, COMPUTED_ATTRS, REFINE_CHECK, REFINE_CHECK_ATTRS, refined
from ..types import CHUNK_PART

if TYPE_CHECKING:  # pragma: no cover  (annotations only: matplotlib is imported where a plot is drawn)
    import xarray as xr
    from matplotlib.figure import Figure


#: The per-point variables of the lyapunov and basin kinds.
EXPONENT_VARIABLES = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")

#: Every ScanOptions field but `samples` (no samples are stored; the kernels get samples=1).
EXPONENT_OPTIONS = {name: None for name in ScanOptions.describe() if name != "samples"}


class Lyapunov(Kind):
    name = "lyapunov"
    title = "Lyapunov exponents"
    description = (
        "The two largest Lyapunov exponents with their standard error, the mean divergence, the regime, "
        "period and escape time, as a curve over one parameter or a map over two."
    )
    min_axes, max_axes = 1, 2
    marker = "regime"
    scan_options = EXPONENT_OPTIONS
    fixed_scan_options = {"samples": 1}
    #: chunks are cut in whole lockstep blocks of the kernels
    align = SUBBLOCK_ALIGN
    resolution_check = True
    tangents = 2
    #: a refined map (option refine) is refined where these differ
    refine_by = (Decider("regime"), Decider("period"), Decider("lle", "refine_lle_tol"))
    #: an inferred point was never checked at half the step
    refine_inferred = {"resolved": -1, JA.TWIN_DIFFERS: -1}
    #: a refined map over x0, v0: an inferred point shares its cell's corner's attractor
    refine_from_corner = (JA.SOURCE,)

    #: a map over x0 and v0 labels every point by its attractor (:mod:`worker.kind_support.job_attractors`)
    extra_options = JA.OPTIONS

    def step_dim(self, spec):
        return omega_dim(spec)

    def variables(self, spec):
        return self.level_variables(spec) + ([Variable(*v) for v in JA.variables(spec)]
                                             if JA.labels_attractors(spec) else [])

    def level_variables(self, spec):
        """The per-point variables (a refined map's `computed`; its cycle keys and sources over
        x0, v0), not those the attractors' merge writes."""
        extra = ([Variable(COMPUTED, tuple(spec.axes), "int8", COMPUTED_ATTRS),
                  Variable(REFINE_CHECK, tuple(spec.axes), "int8", REFINE_CHECK_ATTRS)] if refined(spec) else [])
        if JA.labels_attractors(spec):
            extra += [Variable(*v) for v in JA.point_variables(spec)]
        return per_point_variables(EXPONENT_VARIABLES, tuple(spec.axes)) + extra

    def refine_deciders(self, spec):
        """Regime, period, exponent; over x0, v0 also each point's cycle key, and every cell near
        an aperiodic orbit refined (:func:`worker.kind_support.job_attractors.deciders` says why)."""
        base = tuple(self.refine_by)
        return JA.deciders(spec, base) if JA.labels_attractors(spec) else base

    def refine_max_cell(self, spec):
        """Over x0, v0 cells of at most :data:`worker.kind_support.job_attractors.MAX_INFERRED_CELL`
        steps (why: there); no limit for other maps."""
        return JA.MAX_INFERRED_CELL if JA.labels_attractors(spec) else None

    def trailing_dims(self, spec):
        return JA.trailing_dims(spec) if JA.labels_attractors(spec) else {}

    def coords(self, spec):
        out = super().coords(spec)
        if JA.labels_attractors(spec):
            out.update(JA.coords(spec))
        return out

    def compute_block(self, spec, block, should_stop, fine=None):
        if not JA.labels_attractors(spec):
            return simulate_block(spec, block, should_stop, tangents=self.tangents, keys=EXPONENT_VARIABLES,
                                  fine=fine)
        # the points, their sensitivity twins, and the chunk's attractors (merged by the stage task)
        data = simulate_block(spec, block, should_stop, tangents=self.tangents, fine=fine,
                              keys=EXPONENT_VARIABLES + ("tail", "cycle"), twin_keys=JA.twin_keys(spec))
        if data is None:
            return None
        out = {k: data[k] for k in EXPONENT_VARIABLES}
        out[CHUNK_PART] = JA.chunk_part(spec, data)
        return out

    def stage_tasks(self, spec, plan):
        own = (JA.merge_task(spec, plan),) if JA.labels_attractors(spec) else ()
        return tuple(super().stage_tasks(spec, plan)) + own

    def run_stage_task(self, spec, task, store, should_stop):
        if task.name == JA.MERGE_TASK:
            return JA.run_merge(spec, task, store, should_stop)
        return super().run_stage_task(spec, task, store, should_stop)

    def compute_points(self, spec, indices, should_stop):
        points = coordinates(spec, indices, spec.shape)
        if not JA.labels_attractors(spec):
            return simulate_points(spec, points, len(indices), should_stop, tangents=self.tangents,
                                   keys=EXPONENT_VARIABLES)
        # a refined map over x0, v0: the points with their twins, their cycle keys and their part
        data = simulate_points(spec, points, len(indices), should_stop, tangents=self.tangents,
                               keys=EXPONENT_VARIABLES + ("tail", "cycle"), twin_keys=JA.twin_keys(spec))
        if data is None:
            return None
        return {**{k: data[k] for k in EXPONENT_VARIABLES}, **JA.points_values(spec, data, indices)}

    #: a bifurcation_curve job's curves drawn over a 2-D map of the same plane
    overlay_kinds = ("bifurcation_curve",)

    def overlay_axes(self, ds):
        return tuple(ds["lle"].dims) if ds["lle"].ndim == 2 else ()

    def plot(self, ds, overlay=None):
        """1-D: the exponents over the parameter (standard-error band); 2-D: a heat map of the
        largest in a diverging colour map centred at zero, escaped cells grey; ``overlay``: a
        bifurcation_curve job's curves over the map (:func:`worker.kind_support.plotting.draw_curves`)."""
        fig = plot_exponents(ds)
        if overlay is not None:
            ydim, xdim = ds["lle"].dims
            ax = fig.axes[0]
            P.draw_curves(ax, B.fitting(ds, B.curves(overlay)), xdim, ydim)
            P.add_legend(ax, [P.Line2D([], [], color="k", lw=1.6, label=B.LONG.get(overlay.attrs.get(
                "bifurcation_kind"), "bifurcation") + f" curve (job {str(overlay.attrs.get('job_id'))[:12]})")],
                loc="lower right", fontsize=7, framealpha=0.85)
        return fig

    def findings(self, ds, overlay=None):
        """What the map shows, in words: the shares that are regular, chaotic and escaped, and when they escape."""
        regime = ds["regime"].values
        n = regime.size
        frac = regime_shares(regime)
        text = (f"Of {n} initial conditions: regular {frac['regular']:.1f} %, chaotic {frac['chaotic']:.1f} %, "
                f"escaped {frac['escaped']:.1f} %.")
        counts = R.known_counts(ds)
        if counts is not None:  # a refined map: say which points the shares are of
            alone = regime_shares(regime[np.asarray(ds[R.COMPUTED].values) == 1])
            text += (f" The shares are of every point of the refined map, {counts['computed']} computed and "
                     f"{counts['inferred']} inferred from uniform cells"
                     + (f" ({counts['unknown']} not known yet)" if counts["unknown"] else "")
                     + f"; of the computed points alone, which crowd along the boundaries: regular "
                       f"{alone['regular']:.1f} %, chaotic {alone['chaotic']:.1f} %, escaped {alone['escaped']:.1f} %.")
        lle = ds["lle"].values
        if np.isfinite(lle).any():
            text += f" Largest exponent over the grid {np.nanmax(lle):.3g}."
        text += attractor_findings(ds)
        disagree = []
        if frac["escaped"] > 0:
            when = R.escape_times(ds)
            if when:
                text += " The escapes happen" + when[1:] + "."
            disagree.append(f"{frac['escaped']:.1f} % of the initial conditions escape to infinity (the paper's basins "
                            "show only chaotic and non-chaotic regions)"
                            + ("; not one chaotic initial condition, where the paper shows a basin of chaoticity"
                               if frac["chaotic"] == 0 else ""))
        elif frac["chaotic"] == 0:
            disagree.append("not one chaotic initial condition, where the paper shows a basin of chaoticity")
        return text, disagree



def attractor_findings(ds: xr.Dataset) -> str:
    """What a map over x0, v0 says of its attractors (none where it has no catalogue): how many
    the basin holds, each with its basin fraction (with and without the sensitive points), the
    escaped and sensitive shares, and the basin metrics."""
    cat = R.attractors(ds)
    if cat is None:
        return ""
    n = cat["found"]
    parts = []
    for e in cat["entries"]:
        where = f"through ({e['x']:.3g}, {e['v']:.3g})"
        robust = (f", {R.share_text(e['robust'], e['robust_stderr'])} of the points not flagged sensitive"
                  if np.isfinite(e["robust"]) else "")
        lle = f", mean largest exponent {e['lle']:.3g}" if np.isfinite(e["lle"]) else ""
        parts.append(f"{R.attractor_name(e)} {where}: basin {R.share_text(e['fraction'], e['stderr'])}{robust}{lle}")
    text = (f" The basin holds {n} bounded attractor{'s' if n != 1 else ''}"
            + (f" ({len(cat['entries'])} catalogued)" if len(cat["entries"]) < n else "")
            + (": " + "; ".join(parts) if parts else "") + ".")
    text += f" Escaped: {R.share_text(*cat['escaped'])}"
    if np.isfinite(cat["escaped_robust"][0]):
        text += f" ({R.share_text(*cat['escaped_robust'])} of the points not flagged)"
    if cat["unsettled"][0] > 0:
        text += f"; unsettled: {R.share_text(*cat['unsettled'])}"
    text += "."
    if np.isfinite(cat["sensitive"][0]):
        text += (f" Final-state sensitive (their twin reached another outcome): {R.share_text(*cat['sensitive'])} "
                 "of the points" + ("; their labels are samples, not facts." if cat["sensitive"][0] > 0 else "."))
    if np.isfinite(cat["S_b"]):
        bb = f"{cat['S_bb']:.3f}" if np.isfinite(cat["S_bb"]) else "n/a (no boundary box)"
        text += f" Basin entropy S_b = {cat['S_b']:.3f}, boundary basin entropy S_bb = {bb}"
        text += " (above ln 2: the boundary is fractal)." if np.isfinite(cat["S_bb"]) and cat["S_bb"] > np.log(2) else "."
    if np.isfinite(cat["alpha"]):
        text += f" Uncertainty exponent {cat['alpha']:.2f} ± {cat['alpha_stderr']:.2f} (standard error"
        text += f"; ± {cat['alpha_u95']:.2f} at about 95 %)." if np.isfinite(cat["alpha_u95"]) else ")."
    counts = R.known_counts(ds)
    if counts is not None:  # a refined map: which points each number is of
        text += (f" Refined map: the basin fractions, escaped and unsettled shares, basin entropies and grid pairs "
                 f"are of every point ({counts['computed']} computed, {counts['inferred']} inferred, each inferred "
                 f"point taking the attractor of its uniform cell's points); the mean exponents, the fractions of "
                 f"points not flagged, the sensitive share and the twins' pairs are of the {counts['computed']} "
                 "computed points alone (inferred points have no trajectory and no twin).")
    return text


def regime_shares(regime: np.ndarray) -> dict[str, float]:
    """Percent of ``regime``'s points (all of them, missing ones included in the count) that are
    regular (periodic or quasiperiodic), chaotic and escaped."""
    n = max(1, regime.size)
    return {k: 100.0 * float(np.sum(np.isin(regime, v))) / n for k, v in
            (("regular", (1, 2)), ("chaotic", (3,)), ("escaped", (0,)))}


def plot_exponents(ds: xr.Dataset) -> Figure:
    """1-D: exponents over the parameter; 2-D: heat map of the largest, centred at zero."""
    dims = list(ds["lle"].dims)
    if len(dims) == 1:
        (dim,) = dims
        fig = P.Figure(figsize=(9, 4), layout="constrained")
        ax = fig.add_subplot()
        xs = P.coord(ds, dim)
        xv = np.asarray(xs.values, dtype=float)
        lle = np.asarray(ds["lle"].values, dtype=float)
        ax.axhline(0.0, color="0.6", lw=0.8, ls="--")
        if "lle_stderr" in ds:
            se = np.asarray(ds["lle_stderr"].values, dtype=float)
            ax.fill_between(xv, lle - se, lle + se, color="C0", alpha=0.25, lw=0, label="± standard error")
        ax.plot(xv, lle, color="C0", lw=1.2, label=ds["lle"].attrs.get("long_name", "lle"))
        if "lle2" in ds:
            ax.plot(xv, np.asarray(ds["lle2"].values, dtype=float), color="C1", lw=0.9, ls=":",
                    label=ds["lle2"].attrs.get("long_name", "lle2"))
        escaped = P.escaped_mask(ds, (dim,))
        if escaped is not None:
            P.mark_escaped(ax, xv, escaped)
        ax.set_xlabel(P.label(xs, dim))
        ax.set_ylabel(P.label(ds["lle"], "lle"))
        ax.legend(fontsize=7, loc="best")
        P.title(fig, ds, "Lyapunov exponents", exclude=dims)
        return fig

    ydim, xdim = dims[0], dims[1]
    refined_map = P.COMPUTED in ds  # a refined map: beside it, where it was computed and where inferred
    labelled = R.attractors(ds) is not None  # a map over x0, v0: beside it, the basins of its attractors
    ncol = 1 + refined_map + labelled
    fig = P.Figure(figsize=(7.5 + 6 * (ncol - 1), 5.5), layout="constrained")
    ax = fig.add_subplot(1, ncol, 1)
    P.heatmap(fig, ax, ds, "lle", ydim, xdim)
    if labelled:
        P.attractor_panel(fig, fig.add_subplot(1, ncol, 2), ds, ydim, xdim)
    if refined_map:
        P.known_panel(fig, fig.add_subplot(1, ncol, ncol), ds, ydim, xdim)
    P.title(fig, ds, "Largest Lyapunov exponent", exclude=dims)
    return fig
