"""Numerical options of a scan: one dataclass, with each option's specification beside it.

Duration (``duration``): ``adaptive`` (the default) runs each trajectory as long as its outcome
needs (:mod:`rayduff_kernels.settle` states the tests, their significance levels and windows);
``fixed`` runs every trajectory ``transient_periods`` + ``periods`` forcing periods (the
behaviour before issue 15). Labels follow the same rules in both (:mod:`rayduff_kernels.classify`).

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

    duration: str = _opt(
        "adaptive",
        "how long each trajectory runs: adaptive (the transient ends when the orbit settles: a recurrence "
        "of period <= max_period, a stationarity test, or escape; the averaging window then ends when the "
        "exponent's standard error reaches lle_stderr_target, at most `periods`) or fixed "
        "(transient_periods + periods for every trajectory)",
        choices=("adaptive", "fixed"),
    )
    transient_periods: int = _opt(
        300, "duration fixed: forcing periods integrated and discarded before anything is recorded "
        "(duration adaptive: not used; see max_transient_periods)", minimum=0, maximum=10**6
    )
    periods: int = _opt(
        300,
        "forcing periods recorded after the transient: the averaging window of the Lyapunov "
        "exponents and the stroboscopic series used for the regime (duration adaptive: the longest "
        "averaging window)",
        minimum=1,
        maximum=10**6,
    )
    max_transient_periods: int = _opt(
        5000,
        "duration adaptive: a trajectory not settled after this many forcing periods is labelled unsettled "
        "(its exponents are still averaged over `periods`)",
        minimum=1, maximum=10**7,
    )
    settle_window: int = _opt(
        64,
        "duration adaptive: forcing periods W of each window of the stationarity test (two-sample "
        "Kolmogorov-Smirnov on x(nT), v(nT) and their radius, two consecutive windows)",
        minimum=8, maximum=10**5,
    )
    settle_alpha: float = _opt(
        0.01,
        "duration adaptive: significance level of each stationarity test (x, v and the radius tested at "
        "settle_alpha/3 each); windows agree when none rejects",
        minimum=0.0, maximum=0.5, exclusive_minimum=True,
    )
    settle_cycles: int = _opt(
        4,
        "duration adaptive: a period-p recurrence must hold over this many consecutive cycles, and its "
        "residual must have shrunk against the cycles before enough to put the orbit within periodic_tol",
        minimum=1, maximum=1000,
    )
    chaos_confirm_periods: int = _opt(
        5000,
        "duration adaptive: an orbit whose largest exponent is significantly positive keeps running (state "
        "only) until this many forcing periods in all, to tell a chaotic attractor from a chaotic transient; "
        "an escape or a recurrence meanwhile replaces its label",
        minimum=0, maximum=10**7,
    )
    lle_block_periods: int = _opt(
        10,
        "duration adaptive: forcing periods per block of the averaging window; the standard error of the "
        "largest exponent is that of the block means",
        minimum=1, maximum=10**5,
    )
    lle_stderr_target: float = _opt(
        1e-3,
        "duration adaptive: the averaging window ends once the largest exponent's standard error is at most "
        "this (1/time), after at least max(samples, 5 blocks) periods (2 settle windows for an aperiodic orbit)",
        minimum=0.0, maximum=100.0, exclusive_minimum=True,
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
        "accuracy of a step, as its largest allowed h*rate, rate = max(|da/dv|, sqrt|da/dx|). step_control "
        "step: the step's embedded error estimate must put its h*rate at most accuracy/1.68 (calibrated to "
        "match step_control period at the default), and the rate bound over its run of steps at most 1.7; "
        "step_control period: the rate bounded over the whole period at most accuracy. A step that fails is "
        "split (powers of two, up to max_refinement) until it holds",
        minimum=0.0, maximum=2.5, exclusive_minimum=True,
    )
    step_control: str = _opt(
        "step",
        "accuracy control: step (every RK4 step carries an embedded error estimate; a run of 16 steps that "
        "fails is recomputed, every step split in 2, then 4, then each as its own estimate needs) or period "
        "(the control before issue 17: a period whose h*rate bound exceeds `accuracy` anywhere is recomputed "
        "whole, each step split until the bound holds)",
        choices=("step", "period"),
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
        10, "duration fixed: blocks of the window whose means give the standard error of the largest exponent",
        minimum=2, maximum=10**4,
    )
    max_period: int = _opt(16, "largest period (in forcing periods) detected as periodic", minimum=1,
                           maximum=MAX_PERIOD)
    periodic_tol: float = _opt(
        1e-4,
        "samples repeat when |x(n+p) - x(n)| and |v(n+p) - v(n)| stay below periodic_tol*(1 + attractor size) "
        "(duration adaptive: the residual must also shrink, the estimated distance to the cycle below 100 "
        "times it, when the transient ends)",
        minimum=0.0, maximum=1.0, exclusive_minimum=True,
    )
    chaos_threshold: float = _opt(
        0.01, "a bounded, settled, non-periodic orbit is chaotic when its largest exponent exceeds this (1/time) "
        "and lies more than 3 standard errors above zero (weakly_chaotic when only the latter holds)",
        minimum=0.0, maximum=100.0,
    )
    attractor_points: int = _opt(
        64,
        "stroboscopic points of the end of each window kept to identify its attractor (at least max_period "
        "are kept)",
        minimum=1, maximum=10**4,
    )
    cell_size: float = _opt(
        0.05,
        "side of the cells (x and v units) on which aperiodic attractors are identified: trajectories whose "
        "strobe points occupy the same or neighbouring cells are on one attractor",
        minimum=0.0, maximum=1e6, exclusive_minimum=True,
    )
    cycle_tol: float = _opt(
        1e-3,
        "side of the cells (x and v units) on which periodic attractors are identified: cycles of one period "
        "whose points occupy the same or neighbouring cells are one attractor",
        minimum=0.0, maximum=1e6, exclusive_minimum=True,
    )
    twin: str = _opt(
        "offset",
        "the twin of the final-state sensitivity test: offset (initial state moved by twin_offset in x0 and "
        "v0, same step), half_step (same initial state, half the step) or both (flagged when either differs)",
        choices=("offset", "half_step", "both"),
    )
    twin_offset: float = _opt(
        1e-6, "offset added to x0 and to v0 for an offset twin (x and v units)",
        minimum=0.0, maximum=1.0, exclusive_minimum=True,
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
            raise InputError(("samples",), f"must be <= periods ({self.periods}), got {self.samples}", code="out_of_range",
                             quote=True)
