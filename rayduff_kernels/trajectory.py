"""`trajectory`: x(t), v(t) on a fine time grid, for phase portraits, with the stroboscopic points."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from .integrate import integrate_groups
from .model import resolve_fields
from .options import ScanOptions
from .rhs import ROW, coefficient_rows
from .scan import as_options, steps_per_period

__all__ = ["trajectory"]


def trajectory(params: Mapping[str, object] | None = None, options: ScanOptions | Mapping | None = None, *,
               periods: int = 20, points_per_period: int = 64) -> dict[str, np.ndarray]:
    """Integrate each point through ``options.transient_periods`` and record ``periods`` more.

    The RK4 step is the one :func:`rayduff_kernels.simulate` uses, rounded so that
    ``points_per_period`` divides the steps per period (the dense points lie on the step grid).

    Returns, with ``shape`` the broadcast shape of ``params`` and ``K = periods*points_per_period``:
    ``t`` (shape + (K,)) times of the points (dimensionless time, from t = 0 at the initial
    condition); ``x``, ``v`` (shape + (K,)); ``x_strobe``, ``v_strobe`` (shape + (periods,))
    the states at t = (transient_periods + n) * T, n = 1..periods, which are also points of the
    dense series; ``escape_time`` (shape). Values after an escape are NaN.
    """
    if not isinstance(periods, int) or isinstance(periods, bool) or not 1 <= periods <= 100_000:
        raise ValueError(f"'periods': must be an integer in [1, 100000], got {periods!r}")
    if not isinstance(points_per_period, int) or isinstance(points_per_period, bool) or not 1 <= points_per_period <= 10_000:
        raise ValueError(f"'points_per_period': must be an integer in [1, 10000], got {points_per_period!r}")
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
        dense_points_per_period=points_per_period,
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
