"""Numerical options of a scan: one dataclass, with each option's specification beside it.

Each field's metadata holds its :class:`~rayduff_kernels.validation.Option` (type, default,
bounds, description); the worker's kinds and the HTTP schemas derive their option lists from
:meth:`ScanOptions.option`, and every layer checks values with that same object.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .option_set import OptionSet, option_field
from .types import MAX_PERIOD
from .validation import InputError

__all__ = ["ScanOptions", "CheckMode"]

CheckMode = Literal["none", "sample", "all"]

#: Each field's Option rides in its metadata (:mod:`rayduff_kernels.option_set`).
_opt = option_field


@dataclass(frozen=True)
class ScanOptions(OptionSet):
    """How trajectories are integrated, sampled and classified. Times in forcing periods T."""

    transient_periods: int = _opt(
        300, "forcing periods integrated and discarded before anything is recorded", minimum=0, maximum=10**6
    )
    periods: int = _opt(
        300,
        "forcing periods recorded after the transient: the averaging window of the Lyapunov "
        "exponents and the stroboscopic series used for the regime",
        minimum=1,
        maximum=10**6,
    )
    samples: int = _opt(
        100, "stroboscopic samples x(nT), v(nT) returned: the last ones of the window (at most `periods`)",
        minimum=1, maximum=10**5,
    )
    max_step: float = _opt(
        0.02,
        "largest RK4 step h (time units); steps per period N = max(min_steps_per_period, ceil(T/max_step)), "
        "so samples fall exactly on t = nT",
        minimum=0.0, maximum=10.0, exclusive_minimum=True,
    )
    min_steps_per_period: int = _opt(64, "fewest RK4 steps per forcing period", minimum=4, maximum=10**6)
    escape_radius: float = _opt(
        1e5,
        "a trajectory with |x| or |v| above this (or non-finite) is stopped and labelled escaped; at the "
        "paper's Fig. 9 parameters orbits pass |v| = 1e4 and return, none seen above that returns",
        minimum=1.0, maximum=1e200,
    )
    accuracy: float = _opt(
        0.3,
        "largest allowed h*rate, rate = max(|da/dv|, sqrt|da/dx|) bounded over the period; a period that "
        "exceeds it is recomputed with each step split (powers of two) until it holds (up to max_refinement)",
        minimum=0.0, maximum=2.5, exclusive_minimum=True,
    )
    max_refinement: int = _opt(
        4096, "largest factor by which one period's step may be refined", minimum=1, maximum=2**20
    )
    renorm_periods: int = _opt(
        1, "tangent vectors are renormalised (Gram-Schmidt) every this many periods", minimum=1, maximum=10**4
    )
    warmup_periods: int = _opt(
        20, "tangent vectors are integrated this many periods before the window, unrecorded, to align",
        minimum=0, maximum=10**5,
    )
    lle_blocks: int = _opt(
        10, "blocks of the window whose means give the standard error of the largest exponent",
        minimum=2, maximum=10**4,
    )
    max_period: int = _opt(16, "largest period (in forcing periods) detected as periodic", minimum=1,
                           maximum=MAX_PERIOD)
    periodic_tol: float = _opt(
        1e-4,
        "samples repeat when |x(n+p) - x(n)| and |v(n+p) - v(n)| stay below periodic_tol*(1 + attractor size)",
        minimum=0.0, maximum=1.0, exclusive_minimum=True,
    )
    chaos_threshold: float = _opt(
        0.01, "a bounded, non-periodic orbit is chaotic when its largest exponent exceeds this (1/time)",
        minimum=0.0, maximum=100.0,
    )
    check: str = _opt(
        "sample", "resolution check at half the step: none, a sample of points, or all points",
        choices=("none", "sample", "all"),
    )
    check_fraction: float = _opt(
        0.1, "fraction of points checked when check = sample (chosen from each point's own inputs)",
        minimum=0.0, maximum=1.0,
    )
    check_lle_tol: float = _opt(
        0.01, "exponents agree when they differ by less than this (1/time)", minimum=0.0, maximum=100.0
    )
    check_escape_tol: float = _opt(
        0.01, "escape times agree within this fraction of the escape time", minimum=0.0, maximum=1.0
    )
    check_sample_tol: float = _opt(
        1e-3, "non-chaotic samples agree within this, relative to 1 + attractor size", minimum=0.0, maximum=1.0
    )

    def check_together(self) -> None:
        if self.samples > self.periods:
            raise InputError(("samples",), f"must be <= periods ({self.periods}), got {self.samples}", quote=True)
