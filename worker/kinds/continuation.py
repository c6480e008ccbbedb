"""Continuation: branches of periodic orbits followed in one parameter through their folds, with their bifurcations located and labelled; one dask task per branch.

Inputs (:mod:`worker.kind_support.orbits`): ``parameter``, ``range``, ``seeds`` (one branch each) and
the engine's options (:class:`rayduff_kernels.continuation.ContinuationOptions`, offered as
they are). Each branch is :func:`rayduff_kernels.continuation.continue_orbit` from its seed.

The dataset is along arclength: every per-point variable has dimensions (branch, point), the
point dimension padded to ``max_points`` and missing (the reserved fill values) beyond each
branch's end (``points`` says where); the bifurcation points are variables of their own along
(branch, bifurcation), padded to ``max_bifurcations``, their kind a CF flag.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rayduff_kernels.continuation import BIFURCATION_KINDS, continue_orbit, follow_period_doublings
from rayduff_kernels.model import get_field
from rayduff_kernels.types import RESOLVED_FLAGS, fill_value, flag_attrs
from rayduff_kernels.validation import Option

from ..kind_support import branches as B
from ..kind_support import plotting as P
from ..kind_support.base import Variable
from ..kind_support.orbits import STOP_REASONS, OrbitKind, flags, located_variables, pack_located, pad, values_input

if TYPE_CHECKING:  # pragma: no cover  (annotations only: matplotlib is imported where a plot is drawn)
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["Continuation"]

_U = {"units": "1"}
_PER_POINT = ("branch", "point")
_PER_DOUBLING = ("branch", "doubling")
#: Feigenbaum's delta, the limit of the ratios of successive period-doubling intervals.
FEIGENBAUM_DELTA = 4.669201609102990

CASCADE = Option(
    "cascade_doublings", "integer", 0,
    "follow each seed's period-doubling cascade to this depth (0: no cascade): the branch to its period "
    "doubling, the period-2p branch born there to its own, and so on (branch switching), storing each doubling's "
    "parameter value and the ratios of successive intervals, which tend to Feigenbaum's delta = 4.6692",
    minimum=0, maximum=12)
#: Why a cascade stopped (rayduff_kernels.continuation.Cascade.stop_reason).
CASCADE_STOPS = ("done", "no_doubling", "switch_failed", "not_run")
_PER_BIF = ("branch", "bifurcation")


def _point_variables(parameter: str) -> list[Variable]:
    p = get_field(parameter)
    return [
        Variable("s", _PER_POINT, "float64", {"long_name": "pseudo-arclength along the branch (x, v/Omega and the "
                                              "parameter over parameter_scale count alike)", **_U}),
        Variable(parameter, _PER_POINT, "float64", {"long_name": p.long_name, "units": p.unit,
                                                    "description": f"the continued parameter: {p.description}"}),
        Variable("x", _PER_POINT, "float64", {"long_name": "orbit displacement x at t = 0 (mod T)", **_U}),
        Variable("v", _PER_POINT, "float64", {"long_name": "orbit velocity x' at t = 0 (mod T)", **_U}),
        Variable("x_strobe", _PER_POINT + ("strobe",), "float64",
                 {"long_name": "orbit displacement x(kT), k < period (missing beyond the period)", **_U}),
        Variable("v_strobe", _PER_POINT + ("strobe",), "float64",
                 {"long_name": "orbit velocity x'(kT), k < period (missing beyond the period)", **_U}),
        Variable("amplitude", _PER_POINT, "float64", {"long_name": "orbit amplitude (max x - min x)/2 over its period",
                                                      **_U}),
        Variable("offset", _PER_POINT, "float64", {"long_name": "orbit offset (max x + min x)/2 over its period", **_U}),
        Variable("multiplier_real", _PER_POINT + ("multiplier",), "float64",
                 {"long_name": "Floquet multipliers of the period-th iterate, real part (largest modulus first)", **_U}),
        Variable("multiplier_imag", _PER_POINT + ("multiplier",), "float64",
                 {"long_name": "Floquet multipliers of the period-th iterate, imaginary part", **_U}),
        Variable("stable", _PER_POINT, "int8", {"long_name": "both Floquet multipliers inside the unit circle",
                                                **flag_attrs("unstable", "stable")}),
        Variable("newton_iterations", _PER_POINT, "int16", {"long_name": "period-map evaluations for the point", **_U}),
        Variable("step_error", _PER_POINT, "float64",
                 {"long_name": "distance (scaled) to the branch at half the RK4 step (NaN: not checked)", **_U}),
        Variable("resolved", _PER_POINT, "int8", {"long_name": "half-step resolution check of the point",
                                                  **RESOLVED_FLAGS}),
    ]


def _bifurcation_variables(parameter: str) -> list[Variable]:
    return [
        Variable("bifurcation_kind", _PER_BIF, "int8", {"long_name": "kind of the bifurcation",
                                                       **flags(BIFURCATION_KINDS)}),
        Variable("bifurcation_value", _PER_BIF, "float64", {"long_name": f"{parameter} at the bifurcation", **_U}),
        Variable("bifurcation_bracket_low", _PER_BIF, "float64",
                 {"long_name": f"{parameter} at one end of the final bracket", **_U}),
        Variable("bifurcation_bracket_high", _PER_BIF, "float64",
                 {"long_name": f"{parameter} at the other end of the final bracket", **_U}),
        Variable("bifurcation_tolerance", _PER_BIF, "float64",
                 {"long_name": "arclength width the bifurcation is bracketed to (the stated tolerance, scaled)", **_U}),
        Variable("bifurcation_s", _PER_BIF, "float64", {"long_name": "arclength of the bifurcation", **_U}),
        Variable("bifurcation_index", _PER_BIF, "int32",
                 {"long_name": "the bifurcation lies between points index and index + 1 of its branch", **_U}),
        Variable("bifurcation_x", _PER_BIF, "float64", {"long_name": "orbit displacement at t = 0 (mod T)", **_U}),
        Variable("bifurcation_v", _PER_BIF, "float64", {"long_name": "orbit velocity at t = 0 (mod T)", **_U}),
        Variable("bifurcation_amplitude", _PER_BIF, "float64",
                 {"long_name": "orbit amplitude there (interpolated in arclength between its neighbours)", **_U}),
        Variable("bifurcation_multiplier_real", _PER_BIF + ("multiplier",), "float64",
                 {"long_name": "Floquet multipliers at the bifurcation, real part", **_U}),
        Variable("bifurcation_multiplier_imag", _PER_BIF + ("multiplier",), "float64",
                 {"long_name": "Floquet multipliers at the bifurcation, imaginary part", **_U}),
        Variable("bifurcation_step_error", _PER_BIF, "float64",
                 {"long_name": f"|change of {parameter}| when relocated at half the RK4 step (NaN: not checked)", **_U}),
        Variable("bifurcation_resolved", _PER_BIF, "int8", {"long_name": "half-step check of the bifurcation",
                                                            **RESOLVED_FLAGS}),
    ]


def _cascade_variables(parameter: str) -> list[Variable]:
    return [
        Variable("cascade_value", _PER_DOUBLING, "float64",
                 {"long_name": f"{parameter} at each period doubling of the seed's cascade, in order (missing where "
                               "it stopped early)", **_U}),
        Variable("cascade_period", _PER_DOUBLING, "int16",
                 {"long_name": "period of the orbit that doubles there (forcing periods)", **_U}),
        Variable("feigenbaum_ratio", _PER_DOUBLING, "float64",
                 {"long_name": "ratio of successive doubling intervals (l_k - l_{k-1}) / (l_{k+1} - l_k), stored at "
                               f"k + 1 (missing at the first two): it tends to Feigenbaum's delta {FEIGENBAUM_DELTA:.6f}",
                  **_U}),
        Variable("cascade_stop", ("branch",), "int8", {"long_name": "why the cascade stopped",
                                                       **flags(CASCADE_STOPS)}),
    ]


def _cascade(seed, own, i: int, options, depth: int) -> dict[str, np.ndarray]:
    """The seed's period-doubling cascade to ``depth`` doublings
    (:func:`rayduff_kernels.continuation.follow_period_doublings`) as the branch's cascade variables."""
    try:
        cascade = follow_period_doublings(seed, own["parameter"], own["range"], depth,
                                          direction=own["seeds"][i]["direction"], options=options)
    except ValueError:
        return {"cascade_value": np.full(depth, np.nan), "cascade_period": pad(np.zeros(0), depth, "int16"),
                "feigenbaum_ratio": np.full(depth, np.nan), "cascade_stop": np.int8(CASCADE_STOPS.index("not_run"))}
    values = cascade.values
    ratios = np.full(depth, np.nan)
    r = cascade.ratios()
    ratios[2:2 + r.size] = r
    return {"cascade_value": pad(values, depth, "float64"),
            "cascade_period": pad(np.array([p.period for p in cascade.points]), depth, "int16"),
            "feigenbaum_ratio": ratios, "cascade_stop": np.int8(CASCADE_STOPS.index(cascade.stop_reason))}


def _cascade_words(ds, b: int) -> str:
    """A branch's cascade in words: its doublings and how close its last ratio is to Feigenbaum's delta."""
    name = ds.attrs["parameter"]
    values = np.asarray(ds["cascade_value"].isel(branch=b).values, dtype=float)
    ratios = np.asarray(ds["feigenbaum_ratio"].isel(branch=b).values, dtype=float)
    found = values[np.isfinite(values)]
    if found.size == 0:
        return f"Branch {b}: no period doubling followed."
    text = (f"Branch {b}'s cascade: {found.size} period doublings at {name} = "
            + ", ".join(P.fmt(v) for v in found))
    r = ratios[np.isfinite(ratios)]
    if r.size:
        text += (f"; interval ratios {', '.join(f'{x:.4g}' for x in r)}, the last {abs(r[-1] / FEIGENBAUM_DELTA - 1):.2%}"
                 f" from Feigenbaum's delta {FEIGENBAUM_DELTA:.4f}")
    return text + "."


_PER_BRANCH = [
    Variable("period", ("branch",), "int16", {"long_name": "period of the branch's orbits in forcing periods", **_U}),
    Variable("steps_per_period", ("branch",), "int32", {"long_name": "RK4 steps per forcing period", **_U}),
    Variable("points", ("branch",), "int32", {"long_name": "points on the branch (the rest of its point dimension "
                                                           "is missing)", **_U}),
    Variable("bifurcations_found", ("branch",), "int16",
             {"long_name": "bifurcations located on the branch (those beyond max_bifurcations are not stored)", **_U}),
    Variable("stop_reason", ("branch",), "int8", {"long_name": "why the branch ended", **flags(STOP_REASONS)}),
]


class Continuation(OrbitKind):
    name = "continuation"
    title = "Periodic orbits followed in a parameter"
    description = (
        "Branches of periodic orbits (shooting on the p-th period map, pseudo-arclength continuation through "
        "folds) followed in one parameter from seeds (harmonic-balance solutions, explicit states, a finished "
        "scan's periodic points), with their Floquet multipliers, stability, and folds, branch points, period "
        "doublings and Neimark-Sacker points located to a stated tolerance; one task per branch."
    )
    marker = "stop_reason"
    inputs = OrbitKind.inputs + (values_input("the continued parameter"),)
    extra_options = OrbitKind.extra_options + (CASCADE,)

    def trailing_dims(self, spec):
        o = spec.options
        dims = {"point": o["max_points"], "bifurcation": o["max_bifurcations"], "multiplier": 2,
                "strobe": o["max_period"]}
        if spec.kind_inputs["values"]:
            dims["located"] = 4 * len(spec.kind_inputs["values"])
        if o[CASCADE.name]:
            dims["doubling"] = o[CASCADE.name]
        return dims

    def variables(self, spec):
        name = spec.kind_inputs["parameter"]
        located = located_variables("branch", (name,)) if spec.kind_inputs["values"] else []
        cascade = _cascade_variables(name) if spec.options[CASCADE.name] else []
        return _point_variables(name) + _bifurcation_variables(name) + located + cascade + list(_PER_BRANCH)

    def compute_branch(self, spec, i, seed, options):
        own = spec.kind_inputs
        if not isinstance(seed, Exception):
            try:
                br = continue_orbit(seed, own["parameter"], own["range"], direction=own["seeds"][i]["direction"],
                                    options=options, values=own["values"])
            except ValueError as exc:
                seed = exc
        dims = self.trailing_dims(spec)
        if isinstance(seed, Exception):
            return self._empty(spec, dims, STOP_REASONS.index("seed_failed"))
        out = self._pack(spec, br, dims)
        if "doubling" in dims:
            out.update(_cascade(seed, own, i, options, dims["doubling"]))
        return out

    def _empty(self, spec, dims, reason: int) -> dict[str, np.ndarray]:
        out = {}
        for var in self.variables(spec):
            shape = tuple(dims[d] for d in var.dims[1:])
            out[var.name] = np.full(shape, fill_value(var.dtype), dtype=var.dtype)
        out.update(points=np.int32(0), bifurcations_found=np.int16(0), stop_reason=np.int8(reason))
        if "cascade_stop" in out:
            out["cascade_stop"] = np.int8(CASCADE_STOPS.index("not_run"))
        return out

    def _pack(self, spec, br, dims) -> dict[str, np.ndarray]:
        n, m, per = dims["point"], dims["bifurcation"], dims["strobe"]
        strobe = np.full((len(br), per, 2), np.nan)
        strobe[:, :br.period] = br.strobe
        out = {
            "s": pad(br.s, n, "float64"), br.parameter: pad(br.values, n, "float64"),
            "x": pad(br.x, n, "float64"), "v": pad(br.v, n, "float64"),
            "x_strobe": pad(strobe[..., 0], n, "float64"), "v_strobe": pad(strobe[..., 1], n, "float64"),
            "amplitude": pad(br.amplitude, n, "float64"), "offset": pad(br.offset, n, "float64"),
            "multiplier_real": pad(br.multipliers.real, n, "float64"),
            "multiplier_imag": pad(br.multipliers.imag, n, "float64"),
            "stable": pad(br.stable.astype(np.int8), n, "int8"),
            "newton_iterations": pad(br.newton_iterations, n, "int16"),
            "step_error": pad(br.step_error, n, "float64"), "resolved": pad(br.resolved, n, "int8"),
        }
        bifs = br.bifurcations[:m]
        amp = [float(np.interp(b.s, br.s[b.index:b.index + 2], br.amplitude[b.index:b.index + 2])) for b in bifs]
        columns = {
            "bifurcation_kind": ([BIFURCATION_KINDS.index(b.kind) for b in bifs], "int8"),
            "bifurcation_value": ([b.value for b in bifs], "float64"),
            "bifurcation_bracket_low": ([b.bracket[0] for b in bifs], "float64"),
            "bifurcation_bracket_high": ([b.bracket[1] for b in bifs], "float64"),
            "bifurcation_tolerance": ([b.tolerance for b in bifs], "float64"),
            "bifurcation_s": ([b.s for b in bifs], "float64"),
            "bifurcation_index": ([b.index for b in bifs], "int32"),
            "bifurcation_x": ([b.x for b in bifs], "float64"),
            "bifurcation_v": ([b.v for b in bifs], "float64"),
            "bifurcation_amplitude": (amp, "float64"),
            "bifurcation_multiplier_real": ([b.multipliers.real for b in bifs], "float64"),
            "bifurcation_multiplier_imag": ([b.multipliers.imag for b in bifs], "float64"),
            "bifurcation_step_error": ([b.step_error for b in bifs], "float64"),
            "bifurcation_resolved": ([b.resolved for b in bifs], "int8"),
        }
        for name, (values, dtype) in columns.items():
            arr = np.asarray(values, dtype=dtype).reshape((len(bifs),) + ((2,) if "multiplier" in name else ()))
            out[name] = pad(arr, m, dtype)
        if "located" in dims:
            out.update(pack_located(br.values_found, dims["located"], (br.parameter,)))
        out.update(period=np.int16(br.period), steps_per_period=np.int32(br.steps_per_period),
                   points=np.int32(len(br)), bifurcations_found=np.int16(len(br.bifurcations)),
                   stop_reason=np.int8(STOP_REASONS.index(br.stop_reason)))
        return out

    def findings(self, ds, overlay=None):
        """Each branch in words: where it exists and is stable, its bifurcations with their
        parameter values and multipliers, why it ended, its resolution check; a cascade's
        doublings and Feigenbaum ratios."""
        parts = [B.describe_branch(b, B.family_of(ds)) for b in B.branches(ds)]
        if "cascade_value" in ds:
            parts += [_cascade_words(ds, b) for b in range(ds.sizes["branch"])]
        return " ".join(p for p in parts if p), []

    def plot(self, ds, overlay=None):
        """Each branch's amplitude against the parameter (stable solid, unstable dashed, a colour
        per branch), its bifurcation points marked and labelled; below, the largest Floquet
        multiplier's modulus (1: the stability boundary)."""
        return _plot_continuation(ds)



def _plot_continuation(ds: xr.Dataset) -> Figure:
    name = ds.attrs["parameter"]
    views = B.branches(ds)
    fig = P.Figure(figsize=(9, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[2.2, 1])
    colours = {b.index: f"C{k % 10}" for k, b in enumerate(views)}
    P.draw_branches(top, views, "amplitude", colours.get, label_points=True)
    for b in views:
        mod = np.max(np.hypot(b.multipliers.real, b.multipliers.imag), axis=1) if b.values.size else b.values
        for mask, ls in ((b.stable, "-"), (~b.stable, "--")):
            bottom.plot(b.values, np.where(mask, mod, np.nan), color=colours[b.index], ls=ls, lw=1.1)
    bottom.axhline(1.0, color="0.5", lw=0.8, ls=":")
    bottom.set_yscale("log")
    bottom.set_ylabel("largest |Floquet multiplier|", fontsize=8)
    bottom.set_xlabel(P.label(ds[name], name))
    top.set_ylabel(P.label(ds["amplitude"], "amplitude"))
    top.set_ylim(bottom=0)
    family = B.family_of(ds)
    handles = [P.Line2D([], [], color=colours[b.index], lw=1.6, label=B.branch_label(b, family)) for b in views]
    handles += [P.Line2D([], [], color="k", ls="-", label="stable"), P.Line2D([], [], color="k", ls="--", label="unstable")]
    handles += P.bifurcation_legend()
    top.legend(handles=handles, fontsize=7, loc="upper left", framealpha=0.85)
    P.title(fig, ds, f"Periodic orbits followed in {name}", exclude=(name,))
    return fig
