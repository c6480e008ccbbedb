"""What the kinds' plots share: labels from CF attributes, heat maps, escape marks, titles, PNG output.

A kind draws its own figure (:meth:`worker.kinds.base.Kind.plot`, in the kind's module) from
its job's dataset alone, with the helpers here; :func:`figure` and :func:`render` choose the
kind from ``ds.attrs["kind"]`` through the registry (:mod:`worker.kinds`), so the server's
``plot.png`` route and the user package draw with the same code. Headless matplotlib (Agg):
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

from .reading import COMPUTED, forcing_periods, known_counts, known_note

__all__ = ["figure", "render", "label", "known_panel", "COMPUTED", "LLE_CMAP", "ESCAPED_COLOR", "Figure", "Line2D", "Patch", "ListedColormap",
           "BoundaryNorm", "LogNorm", "Normalize", "forcing_periods"]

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


def figure(ds: xr.Dataset) -> Figure:
    """The figure for ``ds``, drawn by its kind (``ds.attrs["kind"]``); ``ValueError`` for a kind
    that is not registered or draws no plot."""
    from . import KINDS

    kind = KINDS.get(ds.attrs.get("kind"))
    if kind is None:
        raise InputError(("kind",), f"no plot for {ds.attrs.get('kind')!r}; known are {', '.join(KINDS)}",
                         quote=True)
    return kind.plot(ds)


def render(ds: xr.Dataset, dpi: int = 110) -> bytes:
    """PNG bytes of :func:`figure` (``ds`` is loaded into memory first)."""
    fig = figure(ds.load() if hasattr(ds, "load") else ds)
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
