"""Lyapunov curve or map: exponents, regime, period and escape over one or two parameters."""

from __future__ import annotations

from rayduff_kernels.options import ScanOptions

from .base import Kind
from .simulation import SUBBLOCK_ALIGN, omega_dim, per_point_variables, simulate_block

#: The per-point variables of the lyapunov and basin kinds.
EXPONENT_VARIABLES = ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved")

#: Every ScanOptions field but `samples` (no samples are stored; the kernels get samples=1).
EXPONENT_OPTIONS = {name: None for name in ScanOptions.describe() if name != "samples"}


class Lyapunov(Kind):
    name = "lyapunov"
    title = "Lyapunov exponents"
    description = (
        "The two largest Lyapunov exponents with their standard error, the mean divergence, the regime, "
        "period and escape time, as a curve over one parameter or a map over two."
    )
    min_axes, max_axes = 1, 2
    marker = "regime"
    scan_options = EXPONENT_OPTIONS
    fixed_scan_options = {"samples": 1}
    #: chunks are cut in whole lockstep blocks of the kernels
    align = SUBBLOCK_ALIGN
    resolution_check = True
    tangents = 2

    def step_dim(self, spec):
        return omega_dim(spec)

    def variables(self, spec):
        return per_point_variables(EXPONENT_VARIABLES, tuple(spec.axes))

    def compute_block(self, spec, block, should_stop, fine=None):
        return simulate_block(spec, block, should_stop, tangents=self.tangents, keys=EXPONENT_VARIABLES, fine=fine)
