"""The small vocabulary the kernels and every layer above speak in: regime and check codes."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Regime", "REGIME_FLAGS", "RESOLVED_FLAGS"]


class Regime(IntEnum):
    """Long-time behaviour of one trajectory (stored as int8).

    ESCAPED: |x| or |v| passed the escape radius, or the state became non-finite.
    PERIODIC: stroboscopic samples repeat with period p forcing periods (p <= max_period).
    QUASIPERIODIC: bounded, not periodic, largest exponent below the chaos threshold.
    CHAOTIC: bounded, largest exponent above the chaos threshold.
    """

    ESCAPED = 0
    PERIODIC = 1
    QUASIPERIODIC = 2
    CHAOTIC = 3


#: CF flag attributes of the ``regime`` variable.
REGIME_FLAGS = {
    "flag_values": [int(r) for r in Regime],
    "flag_meanings": " ".join(r.name.lower() for r in Regime),
}

#: CF flag attributes of the ``resolved`` variable (the half-step resolution check).
RESOLVED_FLAGS = {
    "flag_values": [-1, 0, 1],
    "flag_meanings": "not_checked disagrees agrees",
}
