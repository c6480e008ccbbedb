"""One picture per scan kind, from the job's dataset alone (headless matplotlib, Agg).

:func:`render` returns PNG bytes and dispatches on ``ds.attrs["kind"]``; :func:`figure` returns
the matplotlib :class:`~matplotlib.figure.Figure` instead (tests inspect its axes). Labels come
from each variable's and coordinate's ``long_name`` and ``units``; parameter symbols from
:mod:`rayduff_kernels.model`. No pyplot: every figure is a bare ``Figure`` on an Agg canvas,
so rendering is thread-safe inside the server.

- bifurcation: stroboscopic x over the scanned parameter (upper frame) and the largest Lyapunov
  exponent below it on the same axis (the paper's layout); escaped points are marked along the
  axis in both frames and counted in the legend.
- lyapunov: 1-D, a curve of the exponents (standard-error band); 2-D, a heat map in a diverging
  colour map centred at zero, escaped cells grey.
- basin: the initial-condition plane in three classes (regular, chaotic, escaped) beside the
  exponent's heat map.
- amplitude: harmonic-balance branches (stable solid, unstable dashed), the simulated up and down
  sweeps as markers, the roots of the paper's printed polynomial in their own style; one colour per
  value of the family parameter.
- trajectory: one phase portrait per case with the stroboscopic points on top.
"""

from __future__ import annotations

import io
import math
from typing import Callable

import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import BoundaryNorm, ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

__all__ = ["render", "figure", "PLOTTERS", "label", "bifurcation", "lyapunov", "basin", "amplitude", "trajectory"]

ESCAPED_COLOR = "#d62728"
LLE_CMAP = "RdBu_r"
#: basin classes: index → (name, colour)
BASIN_CLASSES = (("regular", "#9ecae1"), ("chaotic", "#67000d"), ("escaped", "#fdae6b"))


# ----------------------------------------------------------------------------- labels


def _symbol(name: str) -> str | None:
    try:
        from rayduff_kernels.model import get_field
    except Exception:  # pragma: no cover - the kernels are always there in the service
        return None
    try:
        return get_field(name).symbol
    except ValueError:
        return None


def label(obj: xr.DataArray, fallback: str | None = None) -> str:
    """``long_name [units]`` of a variable or coordinate (its name if it has no long_name)."""
    attrs = getattr(obj, "attrs", {}) or {}
    name = attrs.get("long_name") or fallback or str(getattr(obj, "name", "") or "")
    units = attrs.get("units")
    return f"{name} [{units}]" if units not in (None, "") else name


def _wrap(text: str, width: int = 28) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text


def _fmt(value) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if v == 0 or (1e-3 <= abs(v) < 1e4):
        return f"{v:.4g}"
    return f"{v:.3g}"


def _math_name(name: str) -> str:
    sym = _symbol(name)
    return f"${sym}$" if sym else name


def _fixed_params_text(ds: xr.Dataset, exclude=()) -> str:
    try:
        from rayduff_kernels.model import FIELDS
        names = [p.name for p in FIELDS]
    except Exception:  # pragma: no cover
        names = []
    parts = []
    for name in names:
        if name in exclude or name in ds.coords or name in ds.dims:
            continue
        if name in ds.attrs:
            parts.append(f"{_math_name(name)}={_fmt(ds.attrs[name])}")
    return ", ".join(parts)


def _title(fig: Figure, ds: xr.Dataset, what: str, exclude=()) -> None:
    params = _fixed_params_text(ds, exclude)
    job = ds.attrs.get("job_id")
    head = what + (f"  (job {str(job)[:12]})" if job else "")
    fig.suptitle(head + ("\n" + params if params else ""), fontsize=9)


def _escaped_mask(ds: xr.Dataset, dims) -> np.ndarray | None:
    """True where a trajectory escaped (regime 0, else a finite escape_time)."""
    if "regime" in ds:
        return np.asarray(ds["regime"].transpose(*dims).values) == 0
    if "escape_time" in ds:
        return np.isfinite(np.asarray(ds["escape_time"].transpose(*dims).values, dtype=float))
    return None


def _mark_escaped(ax, xs: np.ndarray, where: np.ndarray, label_it: bool = True) -> None:
    """Red ticks along the bottom of ``ax`` at the parameter values whose orbits escaped."""
    xs = np.asarray(xs)[np.asarray(where, dtype=bool)]
    if xs.size == 0:
        return
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    ax.plot(xs, np.full(xs.shape, 0.03), linestyle="none", marker="|", markersize=9, mew=1.2,
            color=ESCAPED_COLOR, transform=trans, clip_on=False, zorder=5,
            label=f"escaped ({xs.size})" if label_it else None)


def _coord(ds: xr.Dataset, dim: str) -> xr.DataArray:
    if dim in ds.coords:
        return ds.coords[dim]
    return xr.DataArray(np.arange(ds.sizes[dim]), dims=(dim,), name=dim)


def _centred_limits(values: np.ndarray) -> tuple[float, float]:
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    m = float(np.max(np.abs(finite))) if finite.size else 1.0
    if m == 0 or not math.isfinite(m):
        m = 1.0
    return -m, m


def _heatmap(fig: Figure, ax, ds: xr.Dataset, var: str, ydim: str, xdim: str):
    """``var`` over (ydim, xdim) in the diverging map centred at zero, escaped cells grey."""
    da = ds[var].transpose(ydim, xdim)
    xs, ys = _coord(ds, xdim), _coord(ds, ydim)
    vals = np.asarray(da.values, dtype=float)
    lo, hi = _centred_limits(vals)
    mesh = ax.pcolormesh(np.asarray(xs.values), np.asarray(ys.values), np.ma.masked_invalid(vals),
                         cmap=LLE_CMAP, norm=Normalize(vmin=lo, vmax=hi), shading="nearest")
    escaped = _escaped_mask(ds, (ydim, xdim))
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


# ----------------------------------------------------------------------------- kinds


def bifurcation(ds: xr.Dataset) -> Figure:
    """Stroboscopic x over the parameter (upper) and the largest exponent (lower)."""
    xdims = [d for d in ds["x"].dims if d != "sample"]
    main = xdims[0]
    others = xdims[1:]
    cases = _cases(ds, others)
    n = len(cases)
    fig = Figure(figsize=(9, 3.6 * n + 0.8), layout="constrained")
    gs = fig.add_gridspec(2 * n, 1, height_ratios=[2, 1] * n)
    xs = _coord(ds, main)
    xv = np.asarray(xs.values, dtype=float)
    for i, (sel, sel_text) in enumerate(cases):
        sub = ds.isel(sel) if sel else ds
        top = fig.add_subplot(gs[2 * i])
        bottom = fig.add_subplot(gs[2 * i + 1], sharex=top)
        x = np.asarray(sub["x"].transpose(main, "sample").values, dtype=float)
        xx = np.broadcast_to(xv[:, None], x.shape)
        ok = np.isfinite(x)
        top.plot(xx[ok], x[ok], linestyle="none", marker=".", markersize=1.0, color="k", alpha=0.6, rasterized=True)
        top.set_ylabel(_wrap(label(ds["x"], "x")), fontsize=8)
        escaped = _escaped_mask(sub, (main,))
        if escaped is None:
            escaped = ~np.isfinite(x).any(axis=1)
        _mark_escaped(top, xv, escaped)
        if escaped.any():
            top.legend(loc="upper left", fontsize=7, framealpha=0.8)
        if escaped.all():
            top.text(0.5, 0.5, "every orbit escaped to infinity", transform=top.transAxes, ha="center",
                     va="center", color=ESCAPED_COLOR, fontsize=11)
        if sel_text:
            top.set_title(sel_text, fontsize=9)
        top.tick_params(labelbottom=False)
        lle = np.asarray(sub["lle"].transpose(main).values, dtype=float)
        bottom.axhline(0.0, color="0.6", lw=0.8, ls="--")
        bottom.plot(xv, lle, color="C0", lw=0.9, marker=".", markersize=3 if xv.size < 200 else 1.5)
        _mark_escaped(bottom, xv, escaped, label_it=False)
        bottom.set_ylabel(_wrap(label(ds["lle"], "lle"), 20), fontsize=8)
        bottom.set_xlabel(label(xs, main))
        bottom.set_xlim(xv.min() if xv.size else 0, xv.max() if xv.size else 1)
    _title(fig, ds, "Bifurcation diagram and largest Lyapunov exponent", exclude=xdims)
    return fig


def _cases(ds: xr.Dataset, dims, limit: int = 6):
    """(isel dict, title) for every combination of the extra dims (at most ``limit``)."""
    if not dims:
        return [({}, "")]
    out = []
    for idx in np.ndindex(*(ds.sizes[d] for d in dims)):
        sel = dict(zip(dims, idx))
        text = ", ".join(f"{_math_name(d)} = {_fmt(_coord(ds, d).values[i])}" for d, i in sel.items())
        out.append((sel, text))
        if len(out) >= limit:
            break
    return out


def lyapunov(ds: xr.Dataset) -> Figure:
    """1-D: exponents over the parameter; 2-D: heat map of the largest, centred at zero."""
    dims = list(ds["lle"].dims)
    if len(dims) == 1:
        (dim,) = dims
        fig = Figure(figsize=(9, 4), layout="constrained")
        ax = fig.add_subplot()
        xs = _coord(ds, dim)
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
        escaped = _escaped_mask(ds, (dim,))
        if escaped is not None:
            _mark_escaped(ax, xv, escaped)
        ax.set_xlabel(label(xs, dim))
        ax.set_ylabel(label(ds["lle"], "lle"))
        ax.legend(fontsize=7, loc="best")
        _title(fig, ds, "Lyapunov exponents", exclude=dims)
        return fig
    ydim, xdim = dims[0], dims[1]
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.add_subplot()
    _heatmap(fig, ax, ds, "lle", ydim, xdim)
    _title(fig, ds, "Largest Lyapunov exponent", exclude=dims)
    return fig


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
    from matplotlib.colors import LogNorm

    t = np.asarray(ds["escape_time"].transpose(ydim, xdim).values, dtype=float)
    omega = ds["Omega"] if "Omega" in ds.coords else float(ds.attrs.get("Omega", 2 * np.pi))
    if isinstance(omega, xr.DataArray):
        omega = np.asarray(omega.broadcast_like(ds["escape_time"]).transpose(ydim, xdim).values, dtype=float)
    periods = t * np.asarray(omega) / (2 * np.pi)
    finite = periods[np.isfinite(periods) & (periods > 0)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (1.0, 10.0)
    if hi <= lo:
        hi = lo * 1.01 + 1e-9
    xs, ys = _coord(ds, xdim), _coord(ds, ydim)
    mesh = ax.pcolormesh(np.asarray(xs.values), np.asarray(ys.values),
                         np.ma.masked_invalid(np.where(periods > 0, periods, np.nan)),
                         cmap="magma_r", norm=LogNorm(vmin=max(lo, 1e-3), vmax=hi), shading="nearest")
    ax.set_xlabel(label(xs, xdim))
    ax.set_ylabel(label(ys, ydim))
    ax.set_title("escaped orbits: how soon (blank: bounded)", fontsize=9)
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label(str(ds['escape_time'].attrs.get('long_name', 'escape time')).split(' (')[0] + ' [forcing periods]')


def basin(ds: xr.Dataset) -> Figure:
    """Regime classes over the initial conditions beside the largest exponent."""
    dims = list(ds["lle"].dims)
    if len(dims) != 2:
        return lyapunov(ds)
    ydim, xdim = (dims[1], dims[0]) if dims == ["x0", "v0"] else (dims[0], dims[1])
    escaped = _escaped_mask(ds, (ydim, xdim))
    show_escape = "escape_time" in ds and escaped is not None and bool(escaped.any())
    ncol = 3 if show_escape else 2
    fig = Figure(figsize=(6 * ncol, 5), layout="constrained")
    left, right = fig.add_subplot(1, ncol, 1), fig.add_subplot(1, ncol, 2)
    xs, ys = _coord(ds, xdim), _coord(ds, ydim)
    classes = basin_classes(ds, (ydim, xdim))
    colours = [c for _, c in BASIN_CLASSES]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm([-0.5, 0.5, 1.5, 2.5], cmap.N)
    left.pcolormesh(np.asarray(xs.values), np.asarray(ys.values), np.ma.masked_less(classes, 0),
                    cmap=cmap, norm=norm, shading="nearest")
    total = max(int((classes >= 0).sum()), 1)
    handles = [Patch(color=c, label=f"{name} ({100.0 * (classes == i).sum() / total:.0f} %)")
               for i, (name, c) in enumerate(BASIN_CLASSES)]
    left.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8, frameon=False)
    left.set_xlabel(label(xs, xdim))
    left.set_ylabel(label(ys, ydim))
    left.set_title("regime", fontsize=9)
    _heatmap(fig, right, ds, "lle", ydim, xdim)
    right.set_title(ds["lle"].attrs.get("long_name", "lle"), fontsize=9)
    if show_escape:
        _escape_panel(fig, fig.add_subplot(1, ncol, 3), ds, ydim, xdim)
    _title(fig, ds, "Basin of chaoticity", exclude=dims)
    return fig


def _break_jumps(xv: np.ndarray, a: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Insert NaN between consecutive points whose amplitudes differ by more than ``scale``
    (branches are stored by rank, so a fold would otherwise draw a false vertical line)."""
    a = np.asarray(a, dtype=float)
    cut = np.where(np.abs(np.diff(a)) > scale)[0] + 1
    return np.insert(np.asarray(xv, dtype=float), cut, np.nan), np.insert(a, cut, np.nan)


def amplitude(ds: xr.Dataset) -> Figure:
    """Amplitude against the axis, per family value: HB branches, sweeps, paper polynomial."""
    dims = [d for d in ds["A"].dims if d != "branch"]
    main = dims[0]
    family = dims[1] if len(dims) > 1 else None
    xs = _coord(ds, main)
    xv = np.asarray(xs.values, dtype=float)
    fig = Figure(figsize=(9, 5.5), layout="constrained")
    ax = fig.add_subplot()
    fam_values = np.asarray(_coord(ds, family).values) if family else [None]
    nf = len(fam_values)
    A_all = np.asarray(ds["A"].values, dtype=float)
    finite = A_all[np.isfinite(A_all)]
    span = float(finite.max() - finite.min()) if finite.size else 1.0
    jump = max(0.08 * span, 1e-12)
    fam_handles = []
    escaped_any: dict[str, int] = {}
    for j, fv in enumerate(fam_values):
        colour = f"C{j % 10}" if nf <= 10 else _cmap_colour(j, nf)
        sub = ds.isel({family: j}) if family else ds
        A = np.asarray(sub["A"].transpose(main, "branch").values, dtype=float)
        # 0/1 flags (int8 in the store, float with NaN where missing once decoded; bool in old stores)
        stable = (np.asarray(sub["stable"].transpose(main, "branch").values, dtype=float) == 1 if "stable" in sub
                  else np.ones(A.shape, bool))
        for b in range(A.shape[1]):
            a = A[:, b]
            for mask, ls in ((stable[:, b], "-"), (~stable[:, b], "--")):
                y = np.where(mask, a, np.nan)
                x2, y2 = _break_jumps(xv, y, jump)
                if np.isfinite(y2).any():
                    ax.plot(x2, y2, color=colour, ls=ls, lw=1.4 if ls == "-" else 1.0)
        for var, marker in (("sweep_up_A", "^"), ("sweep_down_A", "v")):
            if var in sub:
                y = np.asarray(sub[var].transpose(main).values, dtype=float)
                ax.plot(xv, y, linestyle="none", marker=marker, markersize=3.5, mfc="none", mew=0.7, color=colour, alpha=0.8)
        for var in ("sweep_up_escaped", "sweep_down_escaped"):
            if var in sub:
                esc = np.asarray(sub[var].transpose(main).values, dtype=float) == 1  # NaN (missing) is not 1
                if esc.any():
                    _mark_escaped(ax, xv, esc, label_it=False)
                    escaped_any[var] = escaped_any.get(var, 0) + int(esc.sum())
        if "paper_A" in sub:
            pa = np.asarray(sub["paper_A"].transpose(main, "root").values, dtype=float)
            xx = np.broadcast_to(xv[:, None], pa.shape)
            ok = np.isfinite(pa)
            ax.plot(xx[ok], pa[ok], linestyle="none", marker="x", markersize=3, mew=0.6, color=colour, alpha=0.55)
        if family:
            fam_handles.append(Line2D([], [], color=colour, lw=2, label=f"{_math_name(family)} = {_fmt(fv)}"))
    style = [
        Line2D([], [], color="k", ls="-", lw=1.4, label="harmonic balance, stable"),
        Line2D([], [], color="k", ls="--", lw=1.0, label="harmonic balance, unstable"),
    ]
    if "sweep_up_A" in ds:
        style.append(Line2D([], [], color="k", ls="none", marker="^", mfc="none", label="simulated sweep up"))
    if "sweep_down_A" in ds:
        style.append(Line2D([], [], color="k", ls="none", marker="v", mfc="none", label="simulated sweep down"))
    if "paper_A" in ds:
        style.append(Line2D([], [], color="k", ls="none", marker="x", label="paper's Eq. (8) roots"))
    if escaped_any:
        style.append(Line2D([], [], color=ESCAPED_COLOR, ls="none", marker="|", markersize=9,
                            label="sweep escaped (" + ", ".join(f"{k.split('_')[1]} {v}" for k, v in escaped_any.items()) + ")"))
    leg = ax.legend(handles=style, loc="upper left", fontsize=7, framealpha=0.85)
    if fam_handles:
        ax.add_artist(leg)
        ax.legend(handles=fam_handles, loc="upper right", fontsize=7, framealpha=0.85)
    ax.set_xlabel(label(xs, main))
    ax.set_ylabel(label(ds["A"], "A"))
    ax.set_ylim(bottom=0)
    what = "Frequency-response curves" if main == "Omega" else "Amplitude-response curves"
    _title(fig, ds, what, exclude=dims)
    return fig


def _cmap_colour(j: int, n: int):
    from matplotlib import colormaps

    return colormaps["viridis"](j / max(n - 1, 1))


def trajectory(ds: xr.Dataset) -> Figure:
    """Phase portraits (v against x), one per case, stroboscopic points on top."""
    ncase = ds.sizes.get("case", 1)
    ncol = min(ncase, 4) or 1
    nrow = max(1, math.ceil(ncase / ncol))
    fig = Figure(figsize=(3.4 * ncol + 0.6, 3.2 * nrow + 0.8), layout="constrained")
    case_coords = [c for c in ds.coords if ds.coords[c].dims == ("case",) and c != "case"]
    for i in range(ncase):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        sub = ds.isel(case=i) if "case" in ds.dims else ds
        x = np.asarray(sub["x"].values, dtype=float)
        v = np.asarray(sub["v"].values, dtype=float)
        ax.plot(x, v, color="C0", lw=0.5, alpha=0.8, rasterized=True)
        if "x_strobe" in sub:
            ax.plot(np.asarray(sub["x_strobe"].values, dtype=float), np.asarray(sub["v_strobe"].values, dtype=float),
                    linestyle="none", marker="o", markersize=2.5, color="#e6550d",
                    zorder=3, label="stroboscopic x(nT), v(nT)")
        title = ", ".join(f"{_math_name(c)} = {_fmt(sub.coords[c].values)}" for c in case_coords)
        if not np.isfinite(x).all() or ("regime" in sub and int(sub["regime"].values) == 0):
            title += " (escaped)"
            ax.text(0.5, 0.5, "escaped to infinity" + ("" if np.isfinite(x).any() else "\nduring the transient"),
                    transform=ax.transAxes, ha="center", va="center", color=ESCAPED_COLOR, fontsize=10)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(label(ds["x"], "x"))
        ax.set_ylabel(label(ds["v"], "v"))
        if i == 0 and "x_strobe" in sub:
            ax.legend(fontsize=7, loc="upper right")
    _title(fig, ds, "Phase portraits", exclude=case_coords)
    return fig


PLOTTERS: dict[str, Callable[[xr.Dataset], Figure]] = {
    "bifurcation": bifurcation,
    "lyapunov": lyapunov,
    "basin": basin,
    "amplitude": amplitude,
    "trajectory": trajectory,
}


def figure(ds: xr.Dataset) -> Figure:
    """The figure for ``ds``, chosen by ``ds.attrs["kind"]``; ``ValueError`` for an unknown kind."""
    kind = ds.attrs.get("kind")
    try:
        plotter = PLOTTERS[kind]
    except KeyError:
        raise ValueError(f"'kind': no plot for {kind!r}; known are {', '.join(PLOTTERS)}") from None
    return plotter(ds)


def render(ds: xr.Dataset, dpi: int = 110) -> bytes:
    """PNG bytes of :func:`figure` (``ds`` is loaded into memory first)."""
    fig = figure(ds.load() if hasattr(ds, "load") else ds)
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
