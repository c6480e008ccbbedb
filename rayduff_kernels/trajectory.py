"""`trajectory`: x(t), v(t) on a fine time grid, for phase portraits, with the stroboscopic points."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from .fixed_runner import integrate_groups
from .model import resolve_fields
from .options import ScanOptions
from .rhs import ROW, coefficient_rows
from .scan import as_options, steps_per_period
from .validation import Option, check_options

__all__ = ["trajectory", "TRAJECTORY_OPTIONS"]

#: The keyword options of :func:`trajectory` (the trajectory kind offers them too).
TRAJECTORY_OPTIONS = (
    Option("periods", "integer", 20, "forcing periods recorded after the transient", minimum=1, maximum=100_000),
    Option("points_per_period", "integer", 64,
           "points of x(t), v(t) stored per forcing period (the step is rounded so they lie on it)",
           minimum=1, maximum=10_000),
)
_DEFAULTS = {o.name: o.default for o in TRAJECTORY_OPTIONS}


def trajectory(params: Mapping[str, object] | None = None, options: ScanOptions | Mapping | None = None, *,
               periods: int = _DEFAULTS["periods"],
               points_per_period: int = _DEFAULTS["points_per_period"]) -> dict[str, np.ndarray]:
    """Integrate each point through ``options.transient_periods`` and record ``periods`` more.

    The RK4 step is the one :func:`rayduff_kernels.simulate` uses, rounded so that
    ``points_per_period`` divides the steps per period (the dense points lie on the step grid).

    Returns, with ``shape`` the broadcast shape of ``params`` and ``K = periods*points_per_period``:
    ``t`` (shape + (K,)) times of the points (dimensionless time, from t = 0 at the initial
    condition); ``x``, ``v`` (shape + (K,)); ``x_strobe``, ``v_strobe`` (shape + (periods,))
    the states at t = (transient_periods + n) * T, n = 1..periods, which are also points of the
    dense series; ``escape_time`` (shape). Values after an escape are NaN.
    """
    checked = check_options(TRAJECTORY_OPTIONS, {"periods": periods, "points_per_period": points_per_period})
    periods, points_per_period = checked["periods"], checked["points_per_period"]
    opts = as_options(options)
    shape, table = resolve_fields(params)
    Omega = table[ROW["Omega"]]
    T = 2.0 * np.pi / Omega
    N = steps_per_period(Omega, opts, multiple=points_per_period)
    raw = integrate_groups(
        coefficient_rows(table), T, table[ROW["x0"]].copy(), table[ROW["v0"]].copy(), N,
        tangents=0, transient_periods=opts.transient_periods, warmup_periods=0, periods=periods,
        samples=periods, renorm_periods=1, lle_blocks=2, accuracy=opts.accuracy,
        max_refinement=opts.max_refinement, escape_radius=opts.escape_radius,
        step_control=opts.step_control, dense_points_per_period=points_per_period,
    )
    K = periods * points_per_period
    t = (opts.transient_periods + (np.arange(1, K + 1) / points_per_period))[None, :] * T[:, None]
    dense = raw["dense"]
    after = t > raw["escape_time"][:, None]  # NaN escape time compares False: bounded
    dense[after] = np.nan
    out = {
        "t": t,
        "x": dense[..., 0],
        "v": dense[..., 1],
        "x_strobe": raw["x"],
        "v_strobe": raw["v"],
        "escape_time": raw["escape_time"],
    }
    return {k: a.reshape(shape + a.shape[1:]) for k, a in out.items()}
