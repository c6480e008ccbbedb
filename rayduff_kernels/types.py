"""The small vocabulary the kernels and every layer above speak in: regime, outcome and check codes,
0/1 flags, and the value each stored dtype reserves for "not computed"."""

from __future__ import annotations

from enum import IntEnum

import numpy as np

__all__ = ["Regime", "Outcome", "REGIME_FLAGS", "RESOLVED_FLAGS", "OUTCOME_FLAGS", "SENSITIVE_FLAGS",
           "FILL_VALUES", "fill_value", "flag_attrs", "MAX_PERIOD", "APERIODIC_REGIMES"]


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


#: The regimes of a bounded, settled orbit that does not repeat: those of an aperiodic attractor
#: (:func:`rayduff_kernels.attractors.identify` joins them by the cells their strobe points occupy).
APERIODIC_REGIMES = (int(Regime.QUASIPERIODIC), int(Regime.CHAOTIC), int(Regime.WEAKLY_CHAOTIC))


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

#: The largest period (forcing periods) a periodic orbit is ever given: the bound of the
#: ``max_period`` option (:class:`rayduff_kernels.options.ScanOptions`). Periods lie in
#: [0, MAX_PERIOD], far from int16's reserved fill value.
MAX_PERIOD = 10**4

#: The value that marks a stored point as not computed (yet), per stored dtype: NaN for floats;
#: for integers the dtype's most negative value, which no code, flag or period takes (regime
#: 0..3, resolved -1..1, 0/1 flags, period 0..MAX_PERIOD: checked at import below).
#: DESIGN CHOICE: zarr v3 arrays always have a fill value, read wherever a chunk was never
#: written; with zarr's default 0, a running job's unwritten int8 ``regime`` read as 0,
#: "escaped" (and ``resolved`` 0, "disagrees"): at 7 % progress 0 of 9216 points read as
#: missing. The stores give every variable this value both as the zarr ``fill_value`` and as
#: the CF ``_FillValue``, so xarray masks it (NaN) on reading.
FILL_VALUES: dict[str, float | int] = {
    "float64": float("nan"),
    "float32": float("nan"),
    "int8": int(np.iinfo(np.int8).min),
    "int16": int(np.iinfo(np.int16).min),
    "int32": int(np.iinfo(np.int32).min),
    "int64": int(np.iinfo(np.int64).min),
}


def fill_value(dtype) -> float | int:
    """The reserved "not computed" value of ``dtype`` (:data:`FILL_VALUES`); ``ValueError`` for
    a dtype that has none (bool cannot be missing: store 0/1 flags as int8, :func:`flag_attrs`)."""
    name = np.dtype(dtype).name
    try:
        return FILL_VALUES[name]
    except KeyError:
        raise ValueError(f"dtype: {name} has no reserved fill value; known are {', '.join(FILL_VALUES)}") from None


def flag_attrs(false: str, true: str) -> dict[str, object]:
    """CF flag attributes of a yes/no variable stored as int8 0/1 (so it can also be missing)."""
    return {"flag_values": [0, 1], "flag_meanings": f"{false} {true}"}


def _check_reserved() -> None:
    int8 = FILL_VALUES["int8"]
    taken = (set(REGIME_FLAGS["flag_values"]) | set(RESOLVED_FLAGS["flag_values"]) | set(OUTCOME_FLAGS["flag_values"])
             | set(SENSITIVE_FLAGS["flag_values"]) | {0, 1})
    if int8 in taken:  # pragma: no cover  (a new code must not take the reserved value)
        raise AssertionError(f"int8 fill value {int8} is a code or flag value")
    if not 0 < MAX_PERIOD < np.iinfo(np.int16).max or FILL_VALUES["int16"] >= 0:  # pragma: no cover
        raise AssertionError("periods must fit int16 above its reserved fill value")


_check_reserved()
