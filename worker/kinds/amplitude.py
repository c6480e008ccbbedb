"""Amplitude response: harmonic-balance branches, the time-domain up/down sweep, the paper's
polynomial; along one swept parameter, optionally for a family of values of a second one.

The sweep is sequential along the first axis (each value starts from the previous orbit), so
that axis is never split: a chunk is one or more whole curves of the family.
"""

from __future__ import annotations

import numpy as np

from rayduff_kernels.harmonic_balance import HB_OPTIONS
from rayduff_kernels.model import PARAMETERS
from rayduff_kernels.paper_polynomial import MAX_ROOTS
from rayduff_kernels.sweep import SWEEP_OPTIONS
from rayduff_kernels.types import fill_value, flag_attrs

from .base import Kind, Option, Variable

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
        from rayduff_kernels import amplitude_sweep, harmonic_balance, paper_polynomial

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
