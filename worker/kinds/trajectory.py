"""Phase portraits: x(t), v(t) and the stroboscopic points for one or more cases.

With no axis there is one case at the fixed parameters; with one axis every value of it is
a case, and the axis parameter becomes a coordinate on the ``case`` dimension.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rayduff_kernels import trajectory
from rayduff_kernels.trajectory import TRAJECTORY_OPTIONS

from ..kind_support import plotting as P
from ..kind_support.base import Kind, Variable, axis_attrs

if TYPE_CHECKING:  # pragma: no cover  (annotations only: matplotlib is imported where a plot is drawn)
    import xarray as xr
    from matplotlib.figure import Figure


_U = {"units": "1"}


class Trajectory(Kind):
    name = "trajectory"
    title = "Phase portraits"
    description = (
        "Time series x(t), v(t) after the transient, densely sampled, with the stroboscopic points "
        "x(nT), v(nT); one case, or one case per value of a single axis."
    )
    min_axes, max_axes = 0, 1
    marker = "t"
    #: The integration options ``trajectory`` reads from ScanOptions.
    scan_options = {
        "transient_periods": None,
        "max_step": None,
        "min_steps_per_period": None,
        "escape_radius": None,
        "accuracy": None,
        "max_refinement": None,
        "step_control": None,
    }
    fixed_scan_options = {"samples": 1}
    #: the kernel's own keywords (rayduff_kernels.trajectory): bounds and defaults stated there
    extra_options = TRAJECTORY_OPTIONS

    # the case dimension replaces the axis: grid_dims/coords differ from the base
    def grid_dims(self, spec):
        return {"case": spec.n_points}

    def trailing_dims(self, spec):
        o = spec.options
        return {"time": o["periods"] * o["points_per_period"], "strobe": o["periods"]}

    def coords(self, spec):
        out = {"case": (("case",), np.arange(spec.n_points, dtype=np.int64), {"long_name": "case number"})}
        for name, values in spec.axes.items():
            out[name] = (("case",), values, axis_attrs(name))
        return out

    def variables(self, spec):
        return [
            # t depends on the case (the forcing period does when Omega is the axis): (case, time)
            Variable("t", ("case", "time"), "float64", {"long_name": "time since the initial condition", **_U}),
            Variable("x", ("case", "time"), "float64", {"long_name": "displacement x(t)", **_U}),
            Variable("v", ("case", "time"), "float64", {"long_name": "velocity x'(t)", **_U}),
            Variable("x_strobe", ("case", "strobe"), "float64", {"long_name": "stroboscopic displacement x(nT)", **_U}),
            Variable("v_strobe", ("case", "strobe"), "float64", {"long_name": "stroboscopic velocity x'(nT)", **_U}),
            Variable("escape_time", ("case",), "float64", {"long_name": "time the orbit escaped (NaN if bounded)", **_U}),
        ]

    def compute_block(self, spec, block, should_stop):
        sl = block["case"]
        o = spec.options
        keys = ("t", "x", "v", "x_strobe", "v_strobe", "escape_time")
        rows = {k: [] for k in keys}
        for i in range(sl.start, sl.stop):
            if should_stop():
                return None
            params = dict(spec.params)
            params.update({name: float(values[i]) for name, values in spec.axes.items()})
            out = trajectory(params, spec.scan_options, periods=o["periods"], points_per_period=o["points_per_period"])
            for k in keys:
                rows[k].append(np.asarray(out[k]))
        return {k: np.stack(v, axis=0) for k, v in rows.items()}

    def plot(self, ds):
        """One phase portrait (v against x) per case, the stroboscopic points on top."""
        return _plot_trajectory(ds)

    def findings(self, ds, overlay=None):
        """Each case in words: escaped, a period-p orbit, or not periodic within its stroboscopic points."""
        case_coords = [c for c in ds.coords if ds.coords[c].dims == ("case",) and c != "case"]
        parts, disagree, escaped = [], [], []
        for i in range(ds.sizes["case"]):
            sub = ds.isel(case=i)
            label = ", ".join(f"{c} = {float(sub[c].values):.3g}" for c in case_coords) or f"case {i}"
            x, xs, vs = sub["x"].values, sub["x_strobe"].values, sub["v_strobe"].values
            if not np.isfinite(x).all():
                parts.append(f"{label}: **escapes to infinity**")
                escaped.append(label)
                continue
            size = max(float(np.nanmax(np.abs(x))), 1e-9)
            pts = np.round(np.stack([xs, vs], axis=1) / (1e-3 * (1 + size)))
            distinct = len({tuple(p) for p in pts})
            if distinct <= len(pts) // 3:
                kind = f"period-{distinct} orbit (stroboscopic points repeat)"
            else:
                kind = f"not periodic within {len(pts)} stroboscopic points ({distinct} distinct)"
            parts.append(f"{label}: {kind}, max |x| = {size:.3g}")
        if escaped:
            disagree.append(f"the orbit from (1, 1) escapes to infinity at {', '.join(escaped)}, where the paper shows "
                            "a bounded phase portrait")
        return "; ".join(parts) + ".", disagree



def _plot_trajectory(ds: xr.Dataset) -> Figure:
    """Phase portraits (v against x), one per case, stroboscopic points on top."""
    ncase = ds.sizes.get("case", 1)
    ncol = min(ncase, 4) or 1
    nrow = max(1, math.ceil(ncase / ncol))
    fig = P.Figure(figsize=(3.4 * ncol + 0.6, 3.2 * nrow + 0.8), layout="constrained")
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
        title = ", ".join(f"{P.math_name(c)} = {P.fmt(sub.coords[c].values)}" for c in case_coords)
        if not np.isfinite(x).all() or ("regime" in sub and int(sub["regime"].values) == 0):
            title += " (escaped)"
            ax.text(0.5, 0.5, "escaped to infinity" + ("" if np.isfinite(x).any() else "\nduring the transient"),
                    transform=ax.transAxes, ha="center", va="center", color=P.ESCAPED_COLOR, fontsize=10)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(P.label(ds["x"], "x"))
        ax.set_ylabel(P.label(ds["v"], "v"))
        if i == 0 and "x_strobe" in sub:
            ax.legend(fontsize=7, loc="upper right")
    P.title(fig, ds, "Phase portraits", exclude=case_coords)
    return fig
