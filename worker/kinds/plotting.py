"""What the kinds' plots share: labels from CF attributes, heat maps, escape marks, titles, PNG output.

A kind draws its own figure (:meth:`worker.kinds.base.Kind.plot`, in the kind's module) from
its job's dataset alone, with the helpers here; :func:`figure` and :func:`render` choose the
kind from ``ds.attrs["kind"]`` through the registry (:mod:`worker.kinds`), so the server's
``plot.png`` route and the user package draw with the same code, an overlay too (another job's
branches or bifurcation curves over the plot, :func:`draw_branches`, :func:`draw_curves`, checked
by :func:`worker.kinds.branches.check_overlay`). Headless matplotlib (Agg):
every figure is a bare :class:`~matplotlib.figure.Figure`, no pyplot, so rendering is
thread-safe inside the server.

DESIGN CHOICE: this module imports matplotlib and is imported only where a plot is drawn (the
kinds import it inside their ``plot`` methods), so neither a dask worker nor ``import
rayduff`` pays for matplotlib.
"""

from __future__ import annotations

import io
import math

import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from rayduff_kernels.model import FIELDS, get_field
from rayduff_kernels.validation import InputError

from .reading import COMPUTED, attractor_name, attractors, forcing_periods, known_counts, known_note, share_text

__all__ = ["figure", "render", "label", "known_panel", "COMPUTED", "LLE_CMAP", "ESCAPED_COLOR", "Figure", "Line2D",
           "Patch", "ListedColormap", "BoundaryNorm", "LogNorm", "Normalize", "forcing_periods", "draw_branches",
           "draw_curves", "bifurcation_legend", "overlay_legend", "add_legend", "attractor_panel", "ATTRACTOR_COLOURS"]

ESCAPED_COLOR = "#d62728"
LLE_CMAP = "RdBu_r"


# ----------------------------------------------------------------------------- labels


def _symbol(name: str) -> str | None:
    try:
        return get_field(name).symbol
    except InputError:
        return None


def label(obj: xr.DataArray, fallback: str | None = None) -> str:
    """``long_name [units]`` of a variable or coordinate (its name if it has no long_name)."""
    attrs = getattr(obj, "attrs", {}) or {}
    name = attrs.get("long_name") or fallback or str(getattr(obj, "name", "") or "")
    units = attrs.get("units")
    return f"{name} [{units}]" if units not in (None, "") else name


def wrap(text: str, width: int = 28) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text


def fmt(value) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if v == 0 or (1e-3 <= abs(v) < 1e4):
        return f"{v:.4g}"
    return f"{v:.3g}"


def math_name(name: str) -> str:
    sym = _symbol(name)
    return f"${sym}$" if sym else name


def fixed_params_text(ds: xr.Dataset, exclude=()) -> str:
    parts = []
    for name in (p.name for p in FIELDS):
        if name in exclude or name in ds.coords or name in ds.dims:
            continue
        if name in ds.attrs:
            parts.append(f"{math_name(name)}={fmt(ds.attrs[name])}")
    return ", ".join(parts)


def title(fig: Figure, ds: xr.Dataset, what: str, exclude=()) -> None:
    """The figure's title: what it shows, the job, the fixed parameters; for a refined map how its
    points are known, and the level shown while its job runs (``ds.attrs["level_note"]``)."""
    params = fixed_params_text(ds, exclude)
    job = ds.attrs.get("job_id")
    head = what + (f"  (job {str(job)[:12]})" if job else "")
    notes = [n for n in (ds.attrs.get("level_note"), known_note(ds)) if n]
    fig.suptitle(head + "".join("\n" + n for n in [params, *notes] if n), fontsize=9)


#: Colours of a refined map's points by how they are known: computed, inferred (not yet known: blank).
KNOWN_COLOURS = ("#d9d9d9", "#252525")


def known_panel(fig: Figure, ax, ds: xr.Dataset, ydim: str, xdim: str) -> None:
    """Where a refined map was computed (dark) and where inferred from uniform cells (light);
    blank where not known yet. Inferred points are never shown as computed."""
    flags = np.asarray(ds[COMPUTED].transpose(ydim, xdim).values, dtype=float)
    xs, ys = coord(ds, xdim), coord(ds, ydim)
    ax.pcolormesh(np.asarray(xs.values), np.asarray(ys.values), np.ma.masked_invalid(flags),
                  cmap=ListedColormap(list(KNOWN_COLOURS)), norm=BoundaryNorm([-0.5, 0.5, 1.5], 2), shading="nearest")
    counts = known_counts(ds)
    total = max(1, sum(counts.values()))
    handles = [Patch(color=KNOWN_COLOURS[1], label=f"computed ({100.0 * counts['computed'] / total:.1f} %)"),
               Patch(color=KNOWN_COLOURS[0], label=f"inferred ({100.0 * counts['inferred'] / total:.1f} %)")]
    if counts["unknown"]:
        handles.append(Patch(facecolor="white", edgecolor="0.5",
                             label=f"not known yet ({100.0 * counts['unknown'] / total:.1f} %)"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8, frameon=False)
    ax.set_xlabel(label(xs, xdim))
    ax.set_ylabel(label(ys, ydim))
    ax.set_title("how each point is known", fontsize=9)


#: Colours of a basin's attractors (in catalogue order; the rest share OTHER_COLOUR), escape, unsettled.
ATTRACTOR_COLOURS = ("#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f",
                     "#aec7e8", "#98df8a")
OTHER_COLOUR, ESCAPE_COLOUR, UNSETTLED_COLOUR = "#c7c7c7", "#fdae6b", "#ffffff"


def attractor_panel(fig: Figure, ax, ds: xr.Dataset, ydim: str, xdim: str) -> None:
    """A basin coloured by the attractor each initial condition reaches (a colour per catalogued
    attractor, escape and unsettled their own), with a legend drawn from the catalogue (each
    attractor's kind, period and basin fraction with its standard error) and the points flagged
    sensitive marked (black dots: their twin reached another outcome)."""
    cat = attractors(ds)
    ids = np.asarray(ds["attractor"].transpose(ydim, xdim).values, dtype=float)
    shown = min(len(cat["entries"]), len(ATTRACTOR_COLOURS))
    # classes: 0..shown-1 attractors, shown: other attractors, shown+1 escaped, shown+2 unsettled
    cls = np.where(ids >= shown, shown, ids)
    cls = np.where(ids == -1, shown + 1, np.where(ids == -2, shown + 2, cls))
    cls = np.where(np.isfinite(ids), cls, np.nan)
    colours = list(ATTRACTOR_COLOURS[:shown]) + [OTHER_COLOUR, ESCAPE_COLOUR, UNSETTLED_COLOUR]
    xs, ys = coord(ds, xdim), coord(ds, ydim)
    ax.pcolormesh(np.asarray(xs.values), np.asarray(ys.values), np.ma.masked_invalid(cls),
                  cmap=ListedColormap(colours), norm=BoundaryNorm(np.arange(len(colours) + 1) - 0.5, len(colours)),
                  shading="nearest")
    handles = [Patch(color=ATTRACTOR_COLOURS[e["id"]], label=f"{attractor_name(e)}, {share_text(e['fraction'], e['stderr'])}")
               for e in cat["entries"][:shown]]
    if cat["found"] > shown:
        rest = sum(e["fraction"] for e in cat["entries"][shown:])
        handles.append(Patch(color=OTHER_COLOUR, label=f"{cat['found'] - shown} more attractors"
                             + (f", {100 * rest:.1f} %" if len(cat["entries"]) == cat["found"] else "")))
    handles.append(Patch(color=ESCAPE_COLOUR, label=f"escaped, {share_text(*cat['escaped'])}"))
    if cat["unsettled"][0] > 0:
        handles.append(Patch(facecolor=UNSETTLED_COLOUR, edgecolor="0.5", label=f"unsettled, {share_text(*cat['unsettled'])}"))
    if "sensitive" in ds:
        flag = np.asarray(ds["sensitive"].transpose(ydim, xdim).values, dtype=float) == 1
        if flag.any():
            X, Y = np.meshgrid(np.asarray(xs.values), np.asarray(ys.values))
            ax.plot(X[flag], Y[flag], linestyle="none", marker=".", markersize=2.5, color="k")
        if np.isfinite(cat["sensitive"][0]):
            handles.append(Line2D([], [], linestyle="none", marker=".", color="k",
                                  label=f"sensitive (twin differs), {share_text(*cat['sensitive'])}"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7, frameon=False)
    ax.set_xlabel(label(xs, xdim))
    ax.set_ylabel(label(ys, ydim))
    metrics = f"S_b = {cat['S_b']:.3f}, S_bb = {cat['S_bb']:.3f}" if np.isfinite(cat["S_b"]) else ""
    if np.isfinite(cat["alpha"]):
        metrics += f", uncertainty exponent {cat['alpha']:.3f} ± {cat['alpha_stderr']:.3f}"
    ax.set_title(f"attractors ({cat['found']})" + (f"; {metrics}" if metrics else ""), fontsize=9)


def escaped_mask(ds: xr.Dataset, dims) -> np.ndarray | None:
    """True where a trajectory escaped (regime 0, else a finite escape_time)."""
    if "regime" in ds:
        return np.asarray(ds["regime"].transpose(*dims).values) == 0
    if "escape_time" in ds:
        return np.isfinite(np.asarray(ds["escape_time"].transpose(*dims).values, dtype=float))
    return None


def mark_escaped(ax, xs: np.ndarray, where: np.ndarray, label_it: bool = True) -> None:
    """Red ticks along the bottom of ``ax`` at the parameter values whose orbits escaped."""
    xs = np.asarray(xs)[np.asarray(where, dtype=bool)]
    if xs.size == 0:
        return
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    ax.plot(xs, np.full(xs.shape, 0.03), linestyle="none", marker="|", markersize=9, mew=1.2,
            color=ESCAPED_COLOR, transform=trans, clip_on=False, zorder=5,
            label=f"escaped ({xs.size})" if label_it else None)


def coord(ds: xr.Dataset, dim: str) -> xr.DataArray:
    if dim in ds.coords:
        return ds.coords[dim]
    return xr.DataArray(np.arange(ds.sizes[dim]), dims=(dim,), name=dim)


def centred_limits(values: np.ndarray) -> tuple[float, float]:
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    m = float(np.max(np.abs(finite))) if finite.size else 1.0
    if m == 0 or not math.isfinite(m):
        m = 1.0
    return -m, m


def heatmap(fig: Figure, ax, ds: xr.Dataset, var: str, ydim: str, xdim: str):
    """``var`` over (ydim, xdim) in the diverging map centred at zero, escaped cells grey."""
    da = ds[var].transpose(ydim, xdim)
    xs, ys = coord(ds, xdim), coord(ds, ydim)
    vals = np.asarray(da.values, dtype=float)
    lo, hi = centred_limits(vals)
    mesh = ax.pcolormesh(np.asarray(xs.values), np.asarray(ys.values), np.ma.masked_invalid(vals),
                         cmap=LLE_CMAP, norm=Normalize(vmin=lo, vmax=hi), shading="nearest")
    escaped = escaped_mask(ds, (ydim, xdim))
    handles = []
    if escaped is not None and escaped.any():
        ax.pcolormesh(np.asarray(xs.values), np.asarray(ys.values), np.ma.masked_where(~escaped, escaped.astype(float)),
                      cmap=ListedColormap(["0.55"]), vmin=0, vmax=1, shading="nearest")
        handles.append(Patch(color="0.55", label=f"escaped ({int(escaped.sum())} of {escaped.size})"))
    ax.set_xlabel(label(xs, xdim))
    ax.set_ylabel(label(ys, ydim))
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label(label(ds[var], var))
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)
    return mesh


def cases(ds: xr.Dataset, dims, limit: int = 6):
    """(isel dict, title) for every combination of the extra dims (at most ``limit``)."""
    if not dims:
        return [({}, "")]
    out = []
    for idx in np.ndindex(*(ds.sizes[d] for d in dims)):
        sel = dict(zip(dims, idx))
        text = ", ".join(f"{math_name(d)} = {fmt(coord(ds, d).values[i])}" for d, i in sel.items())
        out.append((sel, text))
        if len(out) >= limit:
            break
    return out


def cmap_colour(j: int, n: int):
    from matplotlib import colormaps

    return colormaps["viridis"](j / max(n - 1, 1))


# ----------------------------------------------------------------------------- branches and curves
#: How a bifurcation point is marked (matplotlib marker) on every plot.
BIFURCATION_MARKERS = {"fold": "s", "branch_point": "^", "period_doubling": "D", "neimark_sacker": "o",
                       "resonance_1_1": "P", "resonance_1_2": "X"}
#: Line widths and opacity: a kind's own branches, and branches drawn over another plot's data.
_BRANCH_STYLE = {"own": {"lw": 1.6, "alpha": 1.0}, "overlay": {"lw": 2.8, "alpha": 0.45}}


def _with_next(mask: np.ndarray) -> np.ndarray:
    """``mask`` with each run extended by one point, so stable and unstable stretches meet."""
    return mask | np.r_[False, mask[:-1]]


def draw_branches(ax, views, y: str, colour_of, *, label_points: bool = False, style: str = "own") -> None:
    """Branches (:func:`worker.kinds.branches.branches`) on ``ax`` against their parameter:
    ``y`` = "amplitude" ((max - min)/2 over the period) or "x" (every strobe point x(kT));
    stable solid, unstable dashed, in ``colour_of(branch index)``; their bifurcations marked
    (and labelled with ``label_points``)."""
    from .branches import SHORT

    look = _BRANCH_STYLE[style]
    for b in views:
        colour = colour_of(b.index)
        ys = [b.amplitude] if y == "amplitude" else [b.x_strobe[:, k] for k in range(b.x_strobe.shape[1])]
        for yy in ys:
            for mask, ls, lw in ((b.stable, "-", look["lw"]), (~b.stable, "--", 0.7 * look["lw"])):
                shown = _with_next(mask)
                if shown.any():
                    ax.plot(b.values, np.where(shown, yy, np.nan), color=colour, ls=ls, lw=lw, alpha=look["alpha"],
                            solid_capstyle="butt")
        for k, pt in enumerate(b.bifurcations):
            if pt["kind"] not in BIFURCATION_MARKERS:
                continue
            yv = pt["amplitude"] if y == "amplitude" else pt["x"]
            ax.plot([pt["value"]], [yv], linestyle="none", marker=BIFURCATION_MARKERS[pt["kind"]], markersize=6,
                    mfc="white", mec=colour if style == "own" else "k", mew=1.2, zorder=6)
            if label_points:
                # staggered: neighbouring points (a period doubling just before a fold) keep apart
                ax.annotate(f"{SHORT[pt['kind']]} {pt['value']:.6g}", (pt["value"], yv), textcoords="offset points",
                            xytext=(4, 4 - 9 * (k % 3)), fontsize=6, color="0.2", zorder=7)


def draw_curves(ax, views, x: str, y: str, colour="k", *, label_points: bool = True) -> None:
    """Bifurcation curves (:func:`worker.kinds.branches.curves`) in the (``x``, ``y``)
    parameter plane: where the condition holds solid (a white halo, to stand out on a map),
    past it dashed; the point each curve started from (a star) and its end points marked."""
    from matplotlib import patheffects

    from .branches import SHORT

    halo = [patheffects.withStroke(linewidth=3.2, foreground="white")]
    for c in views:
        if not c.values.size:
            continue
        ix, iy = c.parameters.index(x), c.parameters.index(y)
        for mask, ls in ((c.valid, "-"), (~c.valid, "--")):
            shown = _with_next(mask)
            if shown.any():
                ax.plot(np.where(shown, c.values[:, ix], np.nan), np.where(shown, c.values[:, iy], np.nan),
                        color=colour, ls=ls, lw=1.6, path_effects=halo, zorder=5)
        ax.plot([c.start[ix]], [c.start[iy]], linestyle="none", marker="*", markersize=9, mfc="white", mec=colour,
                zorder=6)
        for end in c.ends:
            if end["kind"] in BIFURCATION_MARKERS:
                ax.plot([end["values"][ix]], [end["values"][iy]], linestyle="none",
                        marker=BIFURCATION_MARKERS[end["kind"]], markersize=7, mfc="white", mec=colour, zorder=6)
                if label_points:
                    ax.annotate(SHORT[end["kind"]], (end["values"][ix], end["values"][iy]), textcoords="offset points",
                                xytext=(4, 4), fontsize=7, zorder=7)


def bifurcation_legend(kinds=("fold", "branch_point", "period_doubling", "neimark_sacker")) -> list:
    """Legend handles of the bifurcation markers."""
    from .branches import LONG

    return [Line2D([], [], linestyle="none", marker=BIFURCATION_MARKERS[k], mfc="white", mec="k", label=LONG[k])
            for k in kinds]


def overlay_legend(job_id) -> list:
    """Legend handles of branches drawn over a plot (:func:`draw_branches`, style "overlay")."""
    look = _BRANCH_STYLE["overlay"]
    job = str(job_id or "")[:12]
    return [Line2D([], [], color="k", lw=look["lw"], alpha=look["alpha"], label=f"true orbit, stable (job {job})"),
            Line2D([], [], color="k", lw=0.7 * look["lw"], alpha=look["alpha"], ls="--", label="true orbit, unstable"),
            *bifurcation_legend()]


def add_legend(ax, handles, **kw) -> None:
    """A legend of ``handles`` on ``ax``, keeping the one it has (matplotlib keeps only the last)."""
    old = ax.get_legend()
    if old is not None:
        ax.add_artist(old)
    ax.legend(handles=handles, **kw)


def figure(ds: xr.Dataset, overlay: xr.Dataset | None = None) -> Figure:
    """The figure for ``ds``, drawn by its kind (``ds.attrs["kind"]``), with ``overlay``
    (another job's dataset) drawn over it where the kind takes it; ``InputError`` for a kind
    that is not registered or draws no plot, or an overlay it does not take (at ``overlay``)."""
    from . import KINDS
    from .branches import check_overlay

    kind = KINDS.get(ds.attrs.get("kind"))
    if kind is None:
        raise InputError(("kind",), f"no plot for {ds.attrs.get('kind')!r}; known are {', '.join(KINDS)}",
                         code="unknown_name", quote=True)
    if overlay is None:
        return kind.plot(ds)
    check_overlay(kind, ds, overlay)
    return kind.plot(ds, overlay=overlay)


def render(ds: xr.Dataset, dpi: int = 110, overlay: xr.Dataset | None = None) -> bytes:
    """PNG bytes of :func:`figure` (``ds`` and ``overlay`` are loaded into memory first)."""
    load = (lambda d: d.load() if hasattr(d, "load") else d)
    fig = figure(load(ds), None if overlay is None else load(overlay))
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
