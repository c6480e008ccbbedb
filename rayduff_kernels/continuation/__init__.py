"""Continuation of periodic orbits of the forced oscillator and of their bifurcations.

Natively for the forced (non-autonomous) system: an orbit of period p is a fixed point of
the p-th iterate of the period map (:mod:`.shooting`), followed by pseudo-arclength
continuation (:mod:`.arclength`, :mod:`.branch`) with its folds, branch points, period
doublings and Neimark-Sacker points located on the way (:mod:`.bifurcations`), and a
codimension-one bifurcation followed in two parameters (:mod:`.codim2`). Seeds come from
harmonic balance, explicit states or simulations (:mod:`.seeds`); results are plain numpy
arrays in small dataclasses (:mod:`.results`).
"""

from .bifurcations import switch_period_doubling
from .cascade import Cascade, follow_period_doublings
from .branch import continue_orbit
from .codim2 import continue_bifurcation
from .options import ContinuationOptions
from .results import BIFURCATION_KINDS, BifurcationCurve, Branch, SpecialPoint
from .seeds import Seed, harmonic_balance_states, seed_from_harmonic_balance, seed_from_samples, seed_from_state

__all__ = [
    "ContinuationOptions",
    "Seed",
    "seed_from_state",
    "seed_from_harmonic_balance",
    "seed_from_samples",
    "harmonic_balance_states",
    "continue_orbit",
    "switch_period_doubling",
    "follow_period_doublings",
    "Cascade",
    "continue_bifurcation",
    "Branch",
    "SpecialPoint",
    "BifurcationCurve",
    "BIFURCATION_KINDS",
]
