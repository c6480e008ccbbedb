"""The small vocabulary the kernels and every layer above speak in: regime, outcome and check codes."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Regime", "Outcome", "REGIME_FLAGS", "RESOLVED_FLAGS", "OUTCOME_FLAGS", "SENSITIVE_FLAGS"]


class Regime(IntEnum):
    """Long-time behaviour of one trajectory (stored as int8); the rules are in :mod:`.classify`.

    ESCAPED: |x| or |v| passed the escape radius, or the state became non-finite.
    PERIODIC: stroboscopic samples repeat with period p forcing periods (p <= max_period).
    QUASIPERIODIC: bounded and stationary, not periodic; the largest exponent lle within 3
        standard errors of zero and the second exponent negative (an attracting torus).
    CHAOTIC: bounded and stationary; lle above ``chaos_threshold`` and more than 3 standard
        errors above zero.
    UNSETTLED: bounded but not settled: the transient budget (``max_transient_periods``, or the
        fixed window) ended before the orbit repeated or passed the stationarity test, or its
        exponents contradict every attractor (lle significantly below zero without a
        recurrence: a periodic attractor not yet reached, or one of period > max_period;
        lle ~ 0 with a non-negative second exponent; a recurrence whose lle is significantly
        positive: a repelling cycle); or, with no tangent vectors integrated,
        an aperiodic orbit whose exponents are unknown. Never a torus by default.
    WEAKLY_CHAOTIC: bounded and stationary; lle more than 3 standard errors above zero but
        not above ``chaos_threshold`` (a positive exponent too small to call chaos at that
        threshold: a weakly chaotic attractor, or a slow chaotic transient).
    """

    ESCAPED = 0
    PERIODIC = 1
    QUASIPERIODIC = 2
    CHAOTIC = 3
    UNSETTLED = 4
    WEAKLY_CHAOTIC = 5


class Outcome(IntEnum):
    """How a trajectory's run ended (int8), before the exponents label it (:mod:`.classify`).

    ESCAPED: left the escape radius. PERIODIC: the recurrence test settled it (period in
    ``period``). APERIODIC: the stationarity test settled it (or, with fixed windows, it is
    bounded and does not repeat within the window). UNSETTLED: the transient budget ran out.
    """

    ESCAPED = 0
    PERIODIC = 1
    APERIODIC = 2
    UNSETTLED = 3


#: CF flag attributes of the ``regime`` variable.
REGIME_FLAGS = {
    "flag_values": [int(r) for r in Regime],
    "flag_meanings": " ".join(r.name.lower() for r in Regime),
}

#: CF flag attributes of the ``outcome`` variable.
OUTCOME_FLAGS = {
    "flag_values": [int(r) for r in Outcome],
    "flag_meanings": " ".join(r.name.lower() for r in Outcome),
}

#: CF flag attributes of the ``resolved`` variable (the half-step resolution check).
RESOLVED_FLAGS = {
    "flag_values": [-1, 0, 1],
    "flag_meanings": "not_checked disagrees agrees",
}

#: CF flag attributes of the ``sensitive`` variable (final-state sensitivity, :mod:`.sensitivity`).
SENSITIVE_FLAGS = {
    "flag_values": [-1, 0, 1],
    "flag_meanings": "not_checked same_attractor other_outcome",
}
