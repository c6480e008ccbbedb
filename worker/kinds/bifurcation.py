"""Bifurcation diagram: stroboscopic samples x(nT), v(nT) and the largest exponent over 1–2 axes."""

from __future__ import annotations

from rayduff_kernels.options import ScanOptions

from .base import Kind
from .simulation import SUBBLOCK_ALIGN, omega_dim, per_point_variables, sample_variables, simulate_block

_PER_POINT = ("lle", "regime", "period", "escape_time", "resolved")


class Bifurcation(Kind):
    name = "bifurcation"
    title = "Bifurcation diagram"
    description = (
        "Stroboscopic samples x(nT), v(nT) after the transient, with the largest Lyapunov exponent and "
        "the regime, over one (or two) scanned parameters."
    )
    min_axes, max_axes = 1, 2
    marker = "regime"
    scan_options = {name: None for name in ScanOptions.describe()}
    #: chunks are cut in whole lockstep blocks of the kernels
    align = SUBBLOCK_ALIGN
    resolution_check = True
    tangents = 1

    def step_dim(self, spec):
        return omega_dim(spec)

    def adjust_defaults(self, resolved, given):
        # samples defaults to at most the recorded window, so changing `periods` alone is enough
        if "samples" not in given:
            resolved["samples"] = min(resolved["samples"], resolved["periods"])

    def trailing_dims(self, spec):
        return {"sample": spec.options["samples"]}

    def variables(self, spec):
        grid = tuple(spec.axes)
        return sample_variables(grid) + per_point_variables(_PER_POINT, grid)

    def compute_block(self, spec, block, should_stop, fine=None):
        return simulate_block(spec, block, should_stop, tangents=self.tangents, keys=("x", "v") + _PER_POINT, fine=fine)
