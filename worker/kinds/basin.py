"""Basins: the lyapunov variables over a grid of initial conditions (x0, v0)."""

from __future__ import annotations

from .lyapunov import Lyapunov


class Basin(Lyapunov):
    name = "basin"
    title = "Basins of attraction and chaoticity"
    description = (
        "The lyapunov variables (exponents, regime, period, escape) over a grid of initial conditions "
        "x0, v0 at fixed parameters."
    )
    min_axes, max_axes = 2, 2
    axis_names = ("x0", "v0")
    default_axes = {
        "x0": {"start": -2.0, "stop": 2.0, "num": 101},
        "v0": {"start": -2.0, "stop": 2.0, "num": 101},
    }
