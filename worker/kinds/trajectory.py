"""Phase portraits: x(t), v(t) and the stroboscopic points for one or more cases.

With no axis there is one case at the fixed parameters; with one axis every value of it is
a case, and the axis parameter becomes a coordinate on the ``case`` dimension.
"""

from __future__ import annotations

import numpy as np

from rayduff_kernels.trajectory import TRAJECTORY_OPTIONS

from .base import Kind, Variable, axis_attrs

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
        from rayduff_kernels import trajectory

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
