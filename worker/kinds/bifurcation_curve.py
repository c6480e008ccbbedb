"""Two-parameter bifurcation curves (codim 2): a fold, period doubling or Neimark-Sacker point of each seed's branch followed through a second parameter; one dask task per curve.

Inputs: those of :mod:`worker.kind_support.orbits` (``parameter``, ``range``, ``seeds``), the
bifurcation to follow (``bifurcation``; option ``occurrence``: which one of that kind along the
seed's branch), and the second parameter with its range (``second_parameter``,
``second_range``). Each curve: the seed's branch by
:func:`rayduff_kernels.continuation.continue_orbit` up to that bifurcation, then
:func:`rayduff_kernels.continuation.continue_bifurcation` from it to both sides in the second
parameter (the first one varying with it, within ``range``), joined at the point it started
from: the curve in the (parameter, second_parameter) plane on which the bifurcation happens.

Dataset: (curve, point) along the curve, the point dimension padded to 2*max_points - 1 and
missing beyond ``points``; (curve, end) what ended each side (0: the second parameter
decreasing, 1: increasing), with the strong resonance located there where one ends a
Neimark-Sacker curve.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rayduff_kernels.continuation import continue_bifurcation, continue_orbit
from rayduff_kernels.model import get_field
from rayduff_kernels.types import RESOLVED_FLAGS, fill_value, flag_attrs
from rayduff_kernels.validation import InputError, Option

from ..kind_support import branches as B
from ..kind_support import plotting as P
from ..kind_support.base import Variable
from ..kind_support.orbits import (STOP_REASONS, OrbitKind, choice_option, flags, located_variables, option_input,
                                   pack_located, pad, parameter_input, range_input, values_input)

if TYPE_CHECKING:  # pragma: no cover  (annotations only: matplotlib is imported where a plot is drawn)
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["BifurcationCurve", "CURVE_KINDS"]

#: The codimension-one bifurcations a curve can follow.
CURVE_KINDS = ("fold", "period_doubling", "neimark_sacker")
_U = {"units": "1"}
_PT = ("curve", "point")
_END = ("curve", "end")


class BifurcationCurve(OrbitKind):
    name = "bifurcation_curve"
    title = "Two-parameter bifurcation curves"
    description = (
        "The curve in a plane of two parameters on which a fold, period doubling or Neimark-Sacker bifurcation "
        "of a periodic orbit happens: found on each seed's branch in the first parameter, then followed through "
        "the second to both sides (ending at the range, or at a strong resonance); one task per curve."
    )
    dim = "curve"
    marker = "points"
    inputs = OrbitKind.inputs + (
        option_input(choice_option("bifurcation", "the bifurcation to follow", CURVE_KINDS), "bifurcation"),
        parameter_input("second_parameter", "the second parameter the bifurcation is followed through"),
        range_input("second_range", "the second parameter"),
        values_input("the second parameter"),
    )
    extra_options = OrbitKind.extra_options + (
        Option("occurrence", "integer", 1, "which bifurcation of that kind along the seed's branch, in order from "
               "the seed, to follow", minimum=1, maximum=100),
    )

    def continued_in(self, own):
        return (own["parameter"], own["second_parameter"])

    def other_ranges(self, own):
        return [("second_range", own["second_parameter"])]

    def check_inputs(self, own, params, options):
        if own["second_parameter"] == own["parameter"]:
            raise InputError(("second_parameter",), f"must differ from parameter ({own['parameter']})", code="conflict")
        super().check_inputs(own, params, options)

    def attrs(self, spec):
        own = spec.kind_inputs
        return {**super().attrs(spec), "second_parameter": own["second_parameter"],
                "second_min": own["second_range"][0], "second_max": own["second_range"][1],
                "bifurcation_kind": own["bifurcation"]}

    def trailing_dims(self, spec):
        o = spec.options
        dims = {"point": 2 * o["max_points"] - 1, "end": 2, "multiplier": 2}
        if spec.kind_inputs["values"]:
            dims["located"] = 4 * len(spec.kind_inputs["values"])
        return dims

    def variables(self, spec):
        first, second = self.continued_in(spec.kind_inputs)
        along = [Variable(n, _PT, "float64", {**_attrs_of(n), "description": f"{n} on the curve"})
                 for n in (first, second)]
        along += [
            Variable("s", _PT, "float64", {"long_name": "pseudo-arclength from the point the curve started at "
                                           "(negative: the second parameter decreasing first)", **_U}),
            Variable("x", _PT, "float64", {"long_name": "critical orbit's displacement at t = 0 (mod T)", **_U}),
            Variable("v", _PT, "float64", {"long_name": "critical orbit's velocity at t = 0 (mod T)", **_U}),
            Variable("amplitude", _PT, "float64", {"long_name": "critical orbit's amplitude (max x - min x)/2", **_U}),
            Variable("multiplier_real", _PT + ("multiplier",), "float64",
                     {"long_name": "Floquet multipliers of the critical orbit, real part", **_U}),
            Variable("multiplier_imag", _PT + ("multiplier",), "float64",
                     {"long_name": "Floquet multipliers of the critical orbit, imaginary part", **_U}),
            Variable("valid", _PT, "int8", {"long_name": "the defining condition still describes the bifurcation "
                                            "(Neimark-Sacker: a complex pair)", **flag_attrs("invalid", "valid")}),
            Variable("step_error", _PT, "float64", {"long_name": "distance (scaled) to the curve's orbit at half the "
                                                    "RK4 step (NaN: not checked)", **_U}),
            Variable("resolved", _PT, "int8", {"long_name": "half-step resolution check of the point", **RESOLVED_FLAGS}),
        ]
        per = [
            Variable("period", ("curve",), "int16", {"long_name": "period of the critical orbits", **_U}),
            Variable("steps_per_period", ("curve",), "int32", {"long_name": "RK4 steps per forcing period", **_U}),
            Variable(f"start_{first}", ("curve",), "float64", {"long_name": f"{first} where the bifurcation was found "
                                                                            "on the seed's branch", **_U}),
            Variable(f"start_{second}", ("curve",), "float64", {"long_name": f"{second} there", **_U}),
            Variable("end_stop_reason", _END, "int8", {"long_name": "why this side of the curve ended",
                                                       **flags(STOP_REASONS)}),
            Variable("end_kind", _END, "int8", {"long_name": "codimension-two point ending this side (missing: none)",
                                                **flags(("resonance_1_1", "resonance_1_2"))}),
            Variable(f"end_{first}", _END, "float64", {"long_name": f"{first} at that point", **_U}),
            Variable(f"end_{second}", _END, "float64", {"long_name": f"{second} at that point", **_U}),
            Variable("points", ("curve",), "int32", {"long_name": "points on the curve (the rest of its point "
                                                                  "dimension is missing)", **_U}),
        ]
        located = located_variables("curve", (second, first)) if spec.kind_inputs["values"] else []
        return along + located + per

    def compute_branch(self, spec, i, seed, options):
        own = spec.kind_inputs
        first, second = self.continued_in(own)
        dims = self.trailing_dims(spec)
        out = {v.name: np.full(tuple(dims[d] for d in v.dims[1:]), fill_value(v.dtype), dtype=v.dtype)
               for v in self.variables(spec)}
        out["points"] = np.int32(0)
        reasons = STOP_REASONS
        if isinstance(seed, Exception):
            out["end_stop_reason"][:] = reasons.index("seed_failed")
            return out
        k, kind = spec.options["occurrence"], own["bifurcation"]
        try:
            br = continue_orbit(seed, first, own["range"], direction=own["seeds"][i]["direction"], options=options,
                                stop_at=(kind,) if k == 1 else ())
        except ValueError:
            out["end_stop_reason"][:] = reasons.index("seed_failed")
            return out
        found = [b for b in br.bifurcations if b.kind == kind]
        if len(found) < k:
            out["end_stop_reason"][:] = reasons.index("no_bifurcation")
            return out
        point = found[k - 1]
        sides = [continue_bifurcation(point, second, own["second_range"], first_bounds=own["range"], direction=d,
                                      options=options, values=own["values"]) for d in (-1, 1)]
        down, up = sides

        def joined(fn):  # the decreasing side reversed (its first point is the start), then the increasing one
            return np.concatenate([fn(down)[1:][::-1], fn(up)], axis=0)

        n = dims["point"]
        cols = {first: lambda c: c.values[:, 0], second: lambda c: c.values[:, 1], "x": lambda c: c.x,
                "v": lambda c: c.v, "amplitude": lambda c: c.amplitude, "step_error": lambda c: c.step_error,
                "multiplier_real": lambda c: c.multipliers.real, "multiplier_imag": lambda c: c.multipliers.imag}
        for name, fn in cols.items():
            out[name] = pad(joined(fn), n, "float64")
        out["s"] = pad(np.concatenate([-down.s[1:][::-1], up.s]), n, "float64")
        out["valid"] = pad(joined(lambda c: c.valid.astype(np.int8)), n, "int8")
        out["resolved"] = pad(joined(lambda c: c.resolved), n, "int8")
        out["points"] = np.int32(len(down) - 1 + len(up))
        out.update(period=np.int16(point.period), steps_per_period=np.int32(up.steps_per_period))
        out[f"start_{first}"], out[f"start_{second}"] = np.float64(point.value), np.float64(point.params[second])
        if "located" in dims:  # the start point, where a requested value, is in both sides' values_found
            found = sorted({(p.value, p.params[first]): p for p in down.values_found + up.values_found}.values(),
                           key=lambda p: (p.value, p.params[first]))
            out.update(pack_located(found, dims["located"], (second, first)))
        for e, side in enumerate(sides):
            out["end_stop_reason"][e] = reasons.index(side.stop_reason)
            for sp in side.special_points:
                out["end_kind"][e] = ("resonance_1_1", "resonance_1_2").index(sp.kind)
                out[f"end_{second}"][e] = sp.value
                out[f"end_{first}"][e] = sp.params[first]
        return out

    def plot(self, ds, overlay=None):
        """Each curve in the (parameter, second parameter) plane: solid where its condition
        holds, the point it was found at (a star) and the strong resonances ending it marked."""
        return _plot_curves(ds)

    def findings(self, ds, overlay=None):
        """Each curve in words: where it was found, the extent it covers, how each side ended."""
        first, second = B.continued_of(ds)
        kind = B.LONG.get(ds.attrs.get("bifurcation_kind"), "bifurcation")
        parts = []
        for c in B.curves(ds):
            head = f"Curve {c.index} ({kind}, from {c.seed})"
            if not c.values.size:
                why = c.ends[0]["stop"].replace("_", " ") if c.ends else "not computed"
                parts.append(f"{head}: no curve ({why}).")
                continue
            bits = [f"found at ({first}, {second}) = ({c.start[0]:.6f}, {c.start[1]:.6g})",
                    f"{c.values.shape[0]} points over {second} in [{c.values[:, 1].min():.6g}, {c.values[:, 1].max():.6g}]"
                    f", {first} in [{c.values[:, 0].min():.6g}, {c.values[:, 0].max():.6g}]"]
            for e, end in zip(("decreasing", "increasing"), c.ends):
                ends = f"{second} {e}: {end['stop'].replace('_', ' ')}"
                if end["kind"]:
                    ends += (f", a {B.LONG[end['kind']]} at ({first}, {second}) = "
                             f"({end['values'][0]:.6g}, {end['values'][1]:.6g})")
                bits.append(ends)
            parts.append(head + ": " + "; ".join(bits) + ".")
        return " ".join(parts), []


def _attrs_of(name: str) -> dict:
    p = get_field(name)
    return {"long_name": p.long_name, "units": p.unit}


def _plot_curves(ds: xr.Dataset) -> Figure:
    first, second = B.continued_of(ds)
    fig = P.Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.add_subplot()
    views = B.curves(ds)
    for k, c in enumerate(views):
        P.draw_curves(ax, [c], first, second, colour=f"C{k % 10}")
    ax.set_xlabel(P.label(ds[first], first))
    ax.set_ylabel(P.label(ds[second], second))
    handles = [P.Line2D([], [], color=f"C{k % 10}", lw=1.6, label=f"curve {c.index}") for k, c in enumerate(views)]
    handles.append(P.Line2D([], [], linestyle="none", marker="*", mfc="white", mec="k", label="found on the branch"))
    handles += P.bifurcation_legend(("resonance_1_1", "resonance_1_2"))
    ax.legend(handles=handles, fontsize=7, loc="best", framealpha=0.85)
    kind = B.LONG.get(ds.attrs.get("bifurcation_kind"), "bifurcation")
    P.title(fig, ds, f"{kind[0].upper() + kind[1:]} curves in ({first}, {second})", exclude=(first, second))
    return fig
