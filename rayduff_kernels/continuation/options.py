"""Numerical options of a continuation run: one frozen dataclass, documented field by field.

The integration options (step, escape radius) take their defaults and descriptions from
:class:`rayduff_kernels.options.ScanOptions`, so a continuation integrates exactly like a
scan unless told otherwise; every option is an :class:`~rayduff_kernels.validation.Option`,
checked by the one validator.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields

from ..option_set import OptionSet, option_field, option_field_from
from ..options import ScanOptions
from ..validation import InputError

__all__ = ["ContinuationOptions"]


def _from_scan(name: str):
    """A field with the default, description and bounds of ScanOptions' field ``name``."""
    return option_field_from(ScanOptions.option(name))


_opt = option_field


@dataclass(frozen=True)
class ContinuationOptions(OptionSet):
    """How a branch (or a bifurcation curve) is followed. Arclength is measured in scaled
    units: x, v/Omega_seed and (parameter)/``parameter_scale`` count alike."""

    max_step: float = _from_scan("max_step")
    min_steps_per_period: int = _from_scan("min_steps_per_period")
    steps_per_period: int = _opt(
        0, "RK4 steps per forcing period, fixed along the whole branch; 0: automatic, "
        "max(min_steps_per_period, ceil(T_max/max_step)) with T_max the longest period on the branch "
        "(the smallest Omega of the range when Omega is the parameter)", minimum=0, maximum=10**6,
    )
    escape_radius: float = _from_scan("escape_radius")
    ds: float = _opt(0.01, "first pseudo-arclength step (scaled units), clipped to [ds_min, ds_max]", minimum=0.0, maximum=10.0,
                     exclusive_minimum=True)
    ds_min: float = _opt(1e-8, "smallest step; a branch that cannot be followed with it stops",
                         minimum=0.0, maximum=1.0, exclusive_minimum=True)
    ds_max: float = _opt(0.05, "largest step (scaled units)", minimum=0.0, maximum=10.0, exclusive_minimum=True)
    max_points: int = _opt(2000, "most points on one branch (the seed included)", minimum=2, maximum=10**6)
    newton_tol: float = _opt(
        1e-10, "a point is accepted when the shooting residual |Phi^p(z) - z| (scaled) is below "
        "newton_tol*(1 + |z|)", minimum=0.0, maximum=1e-3, exclusive_minimum=True,
    )
    newton_max_iter: int = _opt(8, "most Newton corrections per point", minimum=1, maximum=100)
    max_angle: float = _opt(
        0.3, "largest angle (radians) between successive tangents; a step that turns more is retried "
        "at half the size", minimum=0.0, maximum=1.6, exclusive_minimum=True,
    )
    max_test_change: float = _opt(
        0.3, "largest change per step of the normalised test functions (det(M - I), det(M + I), det(M) - 1 over "
        "sqrt(1 + tr(M)^2 + det(M)^2)); a step that moves them more is retried at half the size",
        minimum=0.0, maximum=10.0, exclusive_minimum=True,
    )
    parameter_scale: float = _opt(
        1.0, "the change of the parameter that counts as much as a unit change of x in the arclength",
        minimum=0.0, maximum=1e6, exclusive_minimum=True,
    )
    detect: str = _opt("all", "bifurcation detection: all (fold, branch point, period doubling, "
                              "Neimark-Sacker) or none", choices=("all", "none"))
    bifurcation_tol: float = _opt(
        1e-9, "a bifurcation is bracketed along the arclength to within this (scaled units); the "
        "parameter's bracket is reported with it", minimum=0.0, maximum=1e-2, exclusive_minimum=True,
    )
    check: str = _opt(
        "all", "resolution check at half the step: all points (orbit shift), bifurcations only "
        "(relocated at half the step), or none", choices=("all", "bifurcations", "none"),
    )
    resolution_tol: float = _opt(
        1e-6, "a point (bifurcation) is resolved when halving the step moves it (its parameter value) by "
        "less than this (scaled units)", minimum=0.0, maximum=1.0, exclusive_minimum=True,
    )
    switch_amplitude: float = _opt(
        1e-3, "distance (scaled units) from a period-doubling point along its eigenvector at which the "
        "period-2p branch is first corrected", minimum=0.0, maximum=1.0, exclusive_minimum=True,
    )

    def check_together(self) -> None:
        if self.ds_min > self.ds_max:
            raise InputError(("ds_min",), f"must be <= ds_max ({self.ds_max}), got {self.ds_min}", code="out_of_range",
                             quote=True)


assert all(f.default is not MISSING for f in fields(ContinuationOptions))
