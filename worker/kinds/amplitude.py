"""Amplitude response: harmonic-balance branches, the time-domain up/down sweep, the paper's
polynomial; along one swept parameter, optionally for a family of values of a second one.

The sweep is sequential along the first axis (each value starts from the previous orbit), so
that axis is never split: a chunk is one or more whole curves of the family.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rayduff_kernels import amplitude_sweep, harmonic_balance, paper_polynomial
from rayduff_kernels.harmonic_balance import HB_OPTIONS
from rayduff_kernels.model import PARAMETERS
from rayduff_kernels.paper_polynomial import MAX_ROOTS
from rayduff_kernels.sweep import SWEEP_OPTIONS
from rayduff_kernels.types import fill_value, flag_attrs

from ..kind_support import branches as B
from ..kind_support import plotting as P
from ..kind_support import reading as R
from ..kind_support.base import Kind, Option, Variable

if TYPE_CHECKING:  # pragma: no cover  (annotations only: matplotlib is imported where a plot is drawn)
    import xarray as xr
    from matplotlib.figure import Figure


_HB = {o.name: o for o in HB_OPTIONS}
_SWEEP = {o.name: o for o in SWEEP_OPTIONS}

_U = {"units": "1"}

#: Yes/no outputs of the kernels (bool) are stored as int8 0/1 flags: a bool cannot be missing,
#: an int8 takes the reserved fill value where a chunk is not computed yet.
FLAG = "int8"

#: Harmonic-balance outputs stored per branch (the kernel's own names).
HB_VARIABLES = {
    "A": ("float64", {"long_name": "harmonic-balance amplitude A", **_U}),
    "xi": ("float64", {"long_name": "harmonic-balance offset xi", **_U}),
    "phase": ("float64", {"long_name": "harmonic-balance phase phi", "units": "rad"}),
    "stable": (FLAG, {"long_name": "all Floquet multipliers inside the unit circle",
                      **flag_attrs("unstable", "stable")}),
    "floquet": ("float64", {"long_name": "largest Floquet multiplier modulus", **_U}),
    "shooting_converged": (FLAG, {"long_name": "multipliers are those of a true periodic orbit found by shooting",
                                  **flag_attrs("not_converged", "converged")}),
}

#: amplitude_sweep output → stored variable.
SWEEP_VARIABLES = {
    "up_A": ("sweep_up_A", "float64", {"long_name": "amplitude of the simulated upward sweep", **_U}),
    "up_xi": ("sweep_up_xi", "float64", {"long_name": "offset of the simulated upward sweep", **_U}),
    "down_A": ("sweep_down_A", "float64", {"long_name": "amplitude of the simulated downward sweep", **_U}),
    "down_xi": ("sweep_down_xi", "float64", {"long_name": "offset of the simulated downward sweep", **_U}),
    "up_escaped": ("sweep_up_escaped", FLAG, {"long_name": "the upward sweep escaped here",
                                              **flag_attrs("bounded", "escaped")}),
    "down_escaped": ("sweep_down_escaped", FLAG, {"long_name": "the downward sweep escaped here",
                                                  **flag_attrs("bounded", "escaped")}),
}


class Amplitude(Kind):
    name = "amplitude"
    #: a continuation job's branches (the true periodic orbits) drawn over the curves
    overlay_kinds = ("continuation",)
    title = "Amplitude response"
    description = (
        "Every harmonic-balance solution (amplitude, offset, phase, stability) along a swept parameter, "
        "the brute-force up and down sweep by simulation, and the real positive roots of the paper's "
        "polynomial (Eq. 8-9); a second axis gives a family of curves."
    )
    min_axes, max_axes = 1, 2
    axis_names = tuple(p.name for p in PARAMETERS)
    marker = "stable"
    #: The sweep's integration options (amplitude_sweep reads only these from ScanOptions).
    scan_options = {"max_step": None, "min_steps_per_period": None, "escape_radius": None}
    #: The kernels' keyword options, offered under the names of this kind (their bounds and
    #: defaults are the kernels' own: rayduff_kernels.harmonic_balance, .sweep, .paper_polynomial).
    extra_options = (
        _HB["max_branches"],
        _HB["steps_per_period"].renamed("hb_steps_per_period"),
        MAX_ROOTS,
        Option("sweep", "boolean", True,
               "run the time-domain up/down sweep (false: its variables are stored missing, NaN once read)"),
        _SWEEP["transient_periods"].renamed("sweep_transient_periods"),
        _SWEEP["average_periods"].renamed("sweep_average_periods"),
    )

    def unsplit_dims(self, spec):
        return (next(iter(spec.axes)),)

    def trailing_dims(self, spec):
        return {"branch": spec.options["max_branches"], "root": spec.options["max_roots"]}

    def variables(self, spec):
        grid = tuple(spec.axes)
        out = [Variable(n, grid + ("branch",), dt, dict(a)) for n, (dt, a) in HB_VARIABLES.items()]
        out += [Variable(n, grid, dt, dict(a)) for n, dt, a in SWEEP_VARIABLES.values()]
        out.append(Variable("paper_A", grid + ("root",), "float64",
                            {"long_name": "real positive roots A of the paper's polynomial (Eq. 8-9)", **_U}))
        return out

    def curve(self, spec, family_value=None, should_stop=lambda: False):
        """One curve along the first axis (at one family value): the stored variables, axis first."""
        names = list(spec.axes)
        axis, values = names[0], spec.axes[names[0]]
        params = dict(spec.params)
        if family_value is not None:
            params[names[1]] = float(family_value)
        o = spec.options
        hb = harmonic_balance(params, axis, values, max_branches=o["max_branches"],
                              steps_per_period=o["hb_steps_per_period"])
        out = {n: np.asarray(hb[n]) for n in HB_VARIABLES}
        out["paper_A"] = np.asarray(paper_polynomial(params, axis, values, max_roots=o["max_roots"])["A"])
        if should_stop():
            return None
        n = len(values)
        if o["sweep"]:
            sw = amplitude_sweep(params, axis, values, spec.scan_options,
                                 transient_periods=o["sweep_transient_periods"],
                                 average_periods=o["sweep_average_periods"])
            for key, (var, _, _) in SWEEP_VARIABLES.items():
                out[var] = np.asarray(sw[key])
        else:
            for key, (var, dt, _) in SWEEP_VARIABLES.items():  # not run: missing (flags too), not "bounded"
                out[var] = np.full(n, fill_value(dt), dtype=dt)
        return out

    def compute_block(self, spec, block, should_stop):
        names = list(spec.axes)
        if len(names) == 1:
            if should_stop():
                return None
            return self.curve(spec, None, should_stop)
        family = spec.axes[names[1]][block[names[1]]]
        curves = []
        for value in family:
            if should_stop():
                return None
            c = self.curve(spec, value, should_stop)
            if c is None:
                return None
            curves.append(c)
        return {k: np.stack([c[k] for c in curves], axis=1) for k in curves[0]}

    def overlay_axes(self, ds):
        return (_dims(ds)[0],)

    def plot(self, ds, overlay=None):
        """Harmonic-balance branches (stable solid, unstable dashed), the simulated up and down
        sweeps as markers, the paper's polynomial roots in their own style; a colour per family
        value. ``overlay``: a continuation job's true orbits over them, thick and translucent in
        their family's colour (stable solid, unstable dashed, bifurcations marked)."""
        return _plot_amplitude(ds, overlay)

    def findings(self, ds, overlay=None):
        """Where harmonic-balance branches coexist, sweeps differ or escape, and how the paper's
        polynomial compares; with ``overlay`` (a continuation job seeded from these harmonic-
        balance solutions), where each true orbit and its harmonic-balance solution exist and
        are stable, in numbers (:func:`compare_true_orbits`)."""
        text, disagree = self._findings(ds)
        if overlay is not None:
            more, differ = compare_true_orbits(ds, overlay)
            text, disagree = text + " " + more, disagree + differ
        return text, disagree

    def _findings(self, ds):
        dims = _dims(ds)
        main = dims[0]
        fam = dims[1] if len(dims) > 1 else None
        x = ds[main].values
        parts, disagree, esc_parts, poly_parts = [], [], [], []
        for j in range(ds.sizes[fam] if fam else 1):
            sub = ds.isel({fam: j}) if fam else ds
            label = f"{fam} = {float(ds[fam].values[j]):.3g}: " if fam else ""
            A = sub["A"].transpose(main, "branch").values
            # 0/1 flags: int8 in the store, float (NaN where missing) once decoded; NaN is not 1
            st = (np.asarray(sub["stable"].transpose(main, "branch").values, dtype=float) == 1) & np.isfinite(A)
            n_stable = st.sum(axis=1)
            bits = []
            multi = n_stable >= 2
            if multi.any():
                bits.append(f"two or more stable harmonic-balance branches coexist (hysteresis, jumps) for {main} in {R.runs(x, multi)}")
            else:
                bits.append("a single stable harmonic-balance branch at most (no hysteresis predicted)")
            if np.isfinite(A).any():
                k = np.unravel_index(np.nanargmax(A), A.shape)
                bits.append(f"largest harmonic-balance A = {A[k]:.3g} at {main} = {x[k[0]]:.3g}")
            up, down = sub["sweep_up_A"].values, sub["sweep_down_A"].values
            if np.isfinite(up).any() and np.isfinite(down).any():
                scale = max(np.nanmax(np.abs(np.concatenate([up, down]))), 1e-9)
                differs = np.abs(up - down) > 0.05 * scale
                if differs.any():
                    bits.append(f"the simulated up and down sweeps differ (hysteresis seen) for {main} in {R.runs(x, differs)}")
                else:
                    bits.append("the simulated up and down sweeps agree (no hysteresis seen)")
            esc_any = np.zeros(len(x), bool)
            for var, way in (("sweep_up_escaped", "upward"), ("sweep_down_escaped", "downward")):
                if var in sub and (np.asarray(sub[var].values, dtype=float) == 1).any():
                    esc = np.asarray(sub[var].values, dtype=float) == 1
                    esc_any |= esc
                    bits.append(f"**the {way} sweep escapes to infinity** for {main} in {R.runs(x, esc)}")
            if esc_any.any():
                esc_parts.append(f"{label.rstrip(': ') or 'the curve'}: {main} in {R.runs(x, esc_any)}")
            if "paper_A" in sub:
                pa = sub["paper_A"].transpose(main, "root").values
                n_paper = np.isfinite(pa).sum(axis=1)
                n_hb = np.isfinite(A).sum(axis=1)
                diff = n_paper != n_hb
                if diff.any():
                    bits.append(f"the paper's Eq. (8) has a different number of positive roots than the harmonic-balance "
                                f"equations (Eq. 2-3) for {main} in {R.runs(x, diff)}")
                pmax = np.array([np.nanmax(r) if np.isfinite(r).any() else np.nan for r in pa])
                hmax = np.array([np.nanmax(r) if np.isfinite(r).any() else np.nan for r in A])
                ok = np.isfinite(pmax) & np.isfinite(hmax)
                if ok.any():
                    rel = np.abs(pmax[ok] - hmax[ok]) / np.maximum(hmax[ok], 1e-9)
                    bits.append(f"its largest root differs from the largest harmonic-balance amplitude by "
                                f"{100 * np.median(rel):.0f} % (median)")
                    if np.median(rel) > 0.1:
                        poly_parts.append(f"{100 * np.median(rel):.0f} %" + (f" at {label.rstrip(': ')}" if label else ""))
            parts.append(label + "; ".join(bits))
        if esc_parts:
            disagree.append("the simulated sweeps (started from rest) escape to infinity, where the paper draws a bounded "
                            "response: " + "; ".join(esc_parts))
        if poly_parts:
            disagree.append("the paper's printed polynomial (Eq. 8-9) does not reproduce the harmonic-balance amplitude of "
                            "its own Eq. 2-3 (median difference of the largest root " + ", ".join(poly_parts) + ")")
        return ". ".join(parts) + ".", disagree



def _break_jumps(xv: np.ndarray, a: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Insert NaN between consecutive points whose amplitudes differ by more than ``scale``
    (branches are stored by rank, so a fold would otherwise draw a false vertical line)."""
    a = np.asarray(a, dtype=float)
    cut = np.where(np.abs(np.diff(a)) > scale)[0] + 1
    return np.insert(np.asarray(xv, dtype=float), cut, np.nan), np.insert(a, cut, np.nan)


def _dims(ds) -> list[str]:
    """The amplitude dataset's axes: the swept one first, then the family's (if any)."""
    return [d for d in ds["A"].dims if d != "branch"]


def _family_index(ds, family: str | None, params: dict) -> int | None:
    """Which family value (index along ``family``) a branch's ``params`` belong to (0 without a family)."""
    if family is None:
        return 0
    hit = np.flatnonzero(np.isclose(np.asarray(ds[family].values, dtype=float), params.get(family, np.nan),
                                    rtol=1e-12, atol=1e-15))
    return int(hit[0]) if hit.size else None


def _track_hb(A: np.ndarray, xi: np.ndarray, j0: int, k0: int, step: int) -> list[tuple[int, int]]:
    """Harmonic balance's solution ``k0`` at grid value ``j0`` followed along the grid in
    direction ``step`` (+1, -1): [(grid index, solution index), ...]. The next value's
    solution is the one nearest in (A, xi), kept only if the present one is in turn the
    nearest to it (mutual nearest neighbours: scale-free, and at a fold, where the solution
    vanishes, the nearest left is another branch's, whose own nearest is not ours). It ends
    where the solution is gone (its fold, to the grid's resolution)."""
    path = [(j0, k0)]
    j = j0 + step
    while 0 <= j < A.shape[0]:
        jp, kp = path[-1]
        d = np.hypot(A[j] - A[jp, kp], xi[j] - xi[jp, kp])
        if not np.isfinite(d).any():
            break
        k = int(np.nanargmin(d))
        back = np.hypot(A[jp] - A[j, k], xi[jp] - xi[j, k])
        if int(np.nanargmin(back)) != kp:
            break
        path.append((j, k))
        j += step
    return path


def _same_runs(mask: np.ndarray, x: np.ndarray, intervals, dx: float) -> bool:
    """Whether the grid values where ``mask`` holds are those inside ``intervals``, to within a grid step ``dx``."""
    inside = np.zeros(x.size, bool)
    for lo, hi in intervals:
        inside |= (x >= lo - dx) & (x <= hi + dx)
    core = np.zeros(x.size, bool)
    for lo, hi in intervals:
        core |= (x >= lo + dx) & (x <= hi - dx)
    return bool(np.all(mask <= inside) and np.all(core <= mask))


def compare_true_orbits(ds, overlay) -> tuple[str, list[str]]:
    """Each true-orbit branch of the continuation job ``overlay`` beside the harmonic-balance
    solution it was seeded from (else the one nearest its first point), in numbers: the range
    of the parameter over which each exists and is stable. Harmonic balance's ranges are grid
    values (its fold lies before the next one); the true orbit's ends are located points
    (folds, bifurcations: :func:`worker.kind_support.branches.stable_intervals`)."""
    dims = _dims(ds)
    main, family = dims[0], (dims[1] if len(dims) > 1 else None)
    x = np.asarray(ds[main].values, dtype=float)
    seeds = B.request_seeds(overlay)
    parts, differ = [], []
    views = [b for b in B.fitting(ds, B.branches(overlay)) if b.values.size]
    # two seeds on one curve (a saddle's orbit and a well's, joined at their fold) give one curve twice: it is
    # described once, from the seed whose orbit is stable (where a sweep would find it), else the first
    def key(b):
        return (_family_index(ds, family, b.params), tuple(sorted(round(p["value"], 6) for p in b.bifurcations
                                                                  if "value" in p)), round(B.existence(b)[1], 6))

    told: dict[tuple, int] = {}
    for b in sorted(views, key=lambda b: (not b.stable[0], b.index)):
        told.setdefault(key(b) if key(b)[1] else (b.index,), b.index)
    for b in views:
        j = _family_index(ds, family, b.params)
        label = f"{family} = {b.params[family]:g}, " if family else ""
        if j is None:
            continue
        same = told.get(key(b) if key(b)[1] else (b.index,))
        if same != b.index:
            parts.append(f"({label}branch {b.index}, from {b.seed}: the curve of branch {same}, from its other end.)")
            continue
        sub = ds.isel({family: j}) if family else ds
        A = np.asarray(sub["A"].transpose(main, "branch").values, dtype=float)
        xi = np.asarray(sub["xi"].transpose(main, "branch").values, dtype=float)
        st = np.asarray(sub["stable"].transpose(main, "branch").values, dtype=float) == 1
        j0 = int(np.argmin(np.abs(x - b.values[0])))
        seed = seeds[b.index] if b.index < len(seeds) else {}
        if seed.get("from") == "harmonic_balance" and seed.get("solution", 0) < A.shape[1] \
                and np.isfinite(A[j0, seed["solution"]]):
            k0 = int(seed["solution"])
        elif np.isfinite(A[j0]).any():
            k0 = int(np.nanargmin(np.hypot(A[j0] - b.amplitude[0], xi[j0] - b.offset[0])))
        else:
            continue
        step = 1 if b.values.size < 2 or b.values[min(1, b.values.size - 1)] >= b.values[0] else -1
        path = _track_hb(A, xi, j0, k0, step)
        js = np.array([p[0] for p in path])
        hb_lo, hb_hi = float(x[js].min()), float(x[js].max())
        end = path[-1][0]
        gone = (f" (its fold lies before {main} = {x[end + step]:.4g})" if 0 <= end + step < x.size else
                " (to the end of the grid)")
        hb_stable = np.zeros(x.size, bool)
        for jj, kk in path:
            hb_stable[jj] = st[jj, kk]
        t_lo, t_hi = B.existence(b)
        t_stable = B.stable_intervals(b)
        bifs = "; ".join(B.describe_bifurcation(p, main) for p in b.bifurcations) or "no bifurcation"
        parts.append(
            f"True orbit vs harmonic balance ({label}branch {b.index}, from {b.seed}): harmonic balance's solution "
            f"exists for {main} in [{hb_lo:.4g}, {hb_hi:.4g}]{gone} and is stable (shooting) for {main} in "
            f"{R.runs(x, hb_stable)}; the true period-{b.period} orbit exists for {main} in [{t_lo:.6g}, {t_hi:.6g}] "
            f"and is stable for {main} in {B.interval_text(t_stable)} ({bifs}; ended: {b.stop_reason.replace('_', ' ')}).")
        dx = float(np.median(np.abs(np.diff(x)))) if x.size > 1 else 0.0
        far = abs((t_hi if step > 0 else t_lo) - (hb_hi if step > 0 else hb_lo)) > dx  # beyond a grid step
        lost = B.loses_stability(b)
        beyond = next((p for p in b.bifurcations if p.get("kind") in ("period_doubling", "neimark_sacker")), None)
        hb_runs = R.runs(x, hb_stable)
        if far or beyond is not None or not _same_runs(hb_stable, x, t_stable, dx):
            if lost is not None:
                note = f"; it loses stability at a {B.LONG[lost['kind']]} at {main} = {lost['value']:.6f}"
            else:
                note = ""
            if beyond is not None and beyond is lost:  # a new period, or a torus: beyond a first-order ansatz
                note += ", a bifurcation the first-order ansatz cannot represent"
            elif beyond is not None:
                note += (f"; its first {B.LONG[beyond['kind']]} (at {main} = {beyond['value']:.6f}) is a bifurcation "
                         "the first-order ansatz cannot represent")
            cut = "" if b.stop_reason in ("bound", "closed_loop") else f" (followed until {b.stop_reason.replace('_', ' ')})"
            differ.append(f"the true period-{b.period} orbit ({label}from {b.seed}) exists for {main} in "
                          f"[{t_lo:.6g}, {t_hi:.6g}]{cut} and is stable for {main} in {B.interval_text(t_stable)}{note}; "
                          f"harmonic balance's solution exists for {main} in [{hb_lo:.4g}, {hb_hi:.4g}]{gone} and is "
                          f"stable for {main} in {hb_runs}")
    return " ".join(parts), differ


def _plot_amplitude(ds: xr.Dataset, overlay: xr.Dataset | None = None) -> Figure:
    """Amplitude against the axis, per family value: HB branches, sweeps, paper polynomial, and
    ``overlay``'s true orbits."""
    dims = _dims(ds)
    main = dims[0]
    family = dims[1] if len(dims) > 1 else None
    xs = P.coord(ds, main)
    xv = np.asarray(xs.values, dtype=float)
    fig = P.Figure(figsize=(10.5, 5.5) if overlay is not None else (9, 5.5), layout="constrained")
    ax = fig.add_subplot()
    fam_values = np.asarray(P.coord(ds, family).values) if family else [None]
    nf = len(fam_values)
    A_all = np.asarray(ds["A"].values, dtype=float)
    finite = A_all[np.isfinite(A_all)]
    span = float(finite.max() - finite.min()) if finite.size else 1.0
    jump = max(0.08 * span, 1e-12)
    fam_handles = []
    escaped_any: dict[str, int] = {}
    for j, fv in enumerate(fam_values):
        colour = f"C{j % 10}" if nf <= 10 else P.cmap_colour(j, nf)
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
                    P.mark_escaped(ax, xv, esc, label_it=False)
                    escaped_any[var] = escaped_any.get(var, 0) + int(esc.sum())
        if "paper_A" in sub:
            pa = np.asarray(sub["paper_A"].transpose(main, "root").values, dtype=float)
            xx = np.broadcast_to(xv[:, None], pa.shape)
            ok = np.isfinite(pa)
            ax.plot(xx[ok], pa[ok], linestyle="none", marker="x", markersize=3, mew=0.6, color=colour, alpha=0.55)
        if family:
            fam_handles.append(P.Line2D([], [], color=colour, lw=2, label=f"{P.math_name(family)} = {P.fmt(fv)}"))
    if overlay is not None:
        views = B.fitting(ds, B.branches(overlay))
        by_index = {v.index: v for v in views}

        def colour_of(b):
            j = _family_index(ds, family, by_index[b].params)
            return "k" if not family or j is None else (f"C{j % 10}" if nf <= 10 else P.cmap_colour(j, nf))

        P.draw_branches(ax, views, "amplitude", colour_of, style="overlay")
    style = [
        P.Line2D([], [], color="k", ls="-", lw=1.4, label="harmonic balance, stable"),
        P.Line2D([], [], color="k", ls="--", lw=1.0, label="harmonic balance, unstable"),
    ]
    if "sweep_up_A" in ds:
        style.append(P.Line2D([], [], color="k", ls="none", marker="^", mfc="none", label="simulated sweep up"))
    if "sweep_down_A" in ds:
        style.append(P.Line2D([], [], color="k", ls="none", marker="v", mfc="none", label="simulated sweep down"))
    if "paper_A" in ds:
        style.append(P.Line2D([], [], color="k", ls="none", marker="x", label="paper's Eq. (8) roots"))
    if overlay is not None:
        style += P.overlay_legend(overlay.attrs.get("job_id"))
    if escaped_any:
        style.append(P.Line2D([], [], color=P.ESCAPED_COLOR, ls="none", marker="|", markersize=9,
                            label="sweep escaped (" + ", ".join(f"{k.split('_')[1]} {v}" for k, v in escaped_any.items()) + ")"))
    if overlay is not None:  # true orbits drawn over the curves: the legends go beside the axes, off the data
        fig.legend(handles=style + fam_handles, loc="outside right upper", fontsize=7, framealpha=0.85)
    else:
        leg = ax.legend(handles=style, loc="upper left", fontsize=7, framealpha=0.85)
        if fam_handles:
            ax.add_artist(leg)
            ax.legend(handles=fam_handles, loc="upper right", fontsize=7, framealpha=0.85)
    ax.set_xlabel(P.label(xs, main))
    ax.set_ylabel(P.label(ds["A"], "A") if overlay is None else
                  "amplitude [1]: harmonic balance's A; the true orbits' (max x - min x)/2")
    ax.set_ylim(bottom=0)
    what = "Frequency-response curves" if main == "Omega" else "Amplitude-response curves"
    P.title(fig, ds, what, exclude=dims)
    return fig
