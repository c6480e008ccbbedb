"""Brute-force amplitude sweep by simulation: up through a parameter range, then down.

Each value starts from the final state of the previous one (the first from (x0, v0)), so
the sweep stays on one attractor until it disappears: jumps and the hysteresis window show
in the time domain, for comparison with :func:`rayduff_kernels.harmonic_balance`.

DESIGN CHOICE: the steady amplitude is (max - min)/2 and the offset (max + min)/2 of x over
the averaging periods, sampled at every RK4 step; for a period-1 orbit close to
xi + A*cos(Omega*t - phi) these are HB's A and xi. For a markedly asymmetric orbit the
offset (max + min)/2 differs from the time mean of x, which is what HB's xi approximates
(Fig. 1 parameters, gamma = 1, F = 0.2226: (max + min)/2 = -0.069, mean -0.036). The state is carried from one value to
the next at t = nT, where every forcing phase restarts at 0, so changing Omega (and hence
the step) between values is consistent.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from .harmonic_balance import validate_axis
from .options import ScanOptions
from .rhs import ROW, coefficient_rows
from .single import advance_extrema
from .validation import InputError, Option, check_options

__all__ = ["amplitude_sweep", "SWEEP_OPTIONS"]

#: The keyword options of :func:`amplitude_sweep` (the amplitude kind offers them too).
SWEEP_OPTIONS = (
    Option("transient_periods", "integer", 200,
           "forcing periods discarded at each value of the sweep before its amplitude is measured",
           minimum=0, maximum=10**6),
    Option("average_periods", "integer", 50,
           "forcing periods over which the sweep measures amplitude and offset at each value",
           minimum=1, maximum=10**6),
)
_DEFAULTS = {o.name: o.default for o in SWEEP_OPTIONS}


def amplitude_sweep(
    params: Mapping,
    axis: str,
    values,
    options: ScanOptions | None = None,
    *,
    transient_periods: int = _DEFAULTS["transient_periods"],
    average_periods: int = _DEFAULTS["average_periods"],
) -> dict[str, np.ndarray]:
    """Steady amplitude and offset by simulation, sweeping ``axis`` up through ``values``
    (in the order given, normally ascending) and then back down.

    ``params``: fixed scalars by public name, including ``x0``, ``v0`` (the first value's
    initial state, and the restart state after an escape); ``values``: 1-D, length n;
    ``options``: :class:`~rayduff_kernels.options.ScanOptions` (``max_step``,
    ``min_steps_per_period`` and ``escape_radius`` are used). At each value,
    ``transient_periods`` forcing periods are discarded, then x is recorded at every step of
    ``average_periods`` periods. The down sweep starts from the up sweep's final state.

    Returns arrays of shape (n,), in the order of ``values``, dimensionless:
    ``up_A``, ``up_xi``, ``down_A``, ``down_xi`` (NaN where escaped), ``up_escaped``,
    ``down_escaped`` (bool); also ``steps_per_period`` (int32). After an escape the next value
    restarts from (x0, v0). Raises ``ValueError`` naming the field for bad input.
    """
    options = options if options is not None else ScanOptions()
    if not isinstance(options, ScanOptions):
        raise InputError(("options",), "must be a ScanOptions or None", quote=True)
    checked = check_options(SWEEP_OPTIONS, {"transient_periods": transient_periods, "average_periods": average_periods})
    transient_periods, average_periods = checked["transient_periods"], checked["average_periods"]
    vals, table = validate_axis(params, axis, values, what="the sweep")
    n = vals.size
    coeffs = coefficient_rows(table)
    omegas = table[ROW["Omega"]]
    start = (float(table[ROW["x0"], 0]) if n else 0.0, float(table[ROW["v0"], 0]) if n else 0.0)
    steps = np.array(
        [max(options.min_steps_per_period, math.ceil(2.0 * math.pi / w / options.max_step)) for w in omegas],
        dtype=np.int32,
    )
    out = {key: np.full(n, np.nan) for key in ("up_A", "up_xi", "down_A", "down_xi")}
    out["up_escaped"] = np.zeros(n, dtype=bool)
    out["down_escaped"] = np.zeros(n, dtype=bool)
    out["steps_per_period"] = steps
    state = start
    for direction, order in (("up", range(n)), ("down", range(n - 1, -1, -1))):
        for i in order:
            c = np.ascontiguousarray(coeffs[:, i])
            x, v, xmin, xmax, escaped = advance_extrema(
                state[0], state[1], c, omegas[i], int(steps[i]),
                int(transient_periods), int(average_periods), float(options.escape_radius),
            )
            out[f"{direction}_escaped"][i] = escaped
            if escaped:
                state = start
            else:
                out[f"{direction}_A"][i] = 0.5 * (xmax - xmin)
                out[f"{direction}_xi"][i] = 0.5 * (xmax + xmin)
                state = (x, v)
    return out
