"""What a continuation returns: a branch along arclength, its special points, and
two-parameter bifurcation curves; plain numpy arrays in small dataclasses.

All quantities are dimensionless (the model's units); arclength ``s`` is in the scaled
units of :mod:`.shooting` (x, v/Omega_ref and parameter/parameter_scale count alike).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["Branch", "SpecialPoint", "BifurcationCurve", "BIFURCATION_KINDS"]

#: labels of :attr:`SpecialPoint.kind` for bifurcations of a period-p orbit
BIFURCATION_KINDS = ("fold", "branch_point", "period_doubling", "neimark_sacker")


@dataclass(frozen=True)
class SpecialPoint:
    """A located point of a branch: a bifurcation, or a point at a requested parameter value.

    - ``kind``: one of :data:`BIFURCATION_KINDS`, ``"value"`` (a requested value), or on a
      two-parameter curve ``"resonance_1_1"`` / ``"resonance_1_2"`` (a strong resonance);
    - ``parameter`` and ``value``: the branch's parameter and its value here;
    - ``x``, ``v``: the orbit's state at t = 0 (mod T); ``period``: in forcing periods;
      ``strobe`` (period, 2): its states at t = 0, T, ..., (period-1)T;
    - ``multipliers`` (2,) complex: Floquet multipliers of the period-th iterate;
    - ``s``: arclength along the branch; ``index``: it lies between points ``index`` and
      ``index + 1`` of the branch's arrays;
    - ``test_function``, ``test_value``: the test function whose zero was located and its
      value at the returned point;
    - ``bracket`` (2,): parameter values at the ends of the final arclength bracket
      [s_a, s_b], |s_b - s_a| <= ``tolerance`` (the stated tolerance, scaled arclength);
    - ``step_error``: |value at half the RK4 step - value| (NaN where not checked);
      ``resolved``: 1 below the options' resolution_tol, 0 above, -1 not checked;
    - ``steps_per_period``: RK4 steps per forcing period of the branch;
    - ``params``: every model parameter at the point.
    """

    kind: str
    parameter: str
    value: float
    x: float
    v: float
    period: int
    strobe: np.ndarray
    multipliers: np.ndarray
    s: float
    index: int
    test_function: str
    test_value: float
    bracket: np.ndarray
    tolerance: float
    step_error: float
    resolved: int
    steps_per_period: int
    params: dict[str, float] = field(repr=False)


@dataclass(frozen=True)
class Branch:
    """A branch of period-``period`` orbits followed in ``parameter``; arrays of length n
    (points in arclength order, the seed first):

    - ``s`` (n,): arclength (scaled units); ``values`` (n,): the parameter;
    - ``x``, ``v`` (n,): state at t = 0 (mod T); ``strobe`` (n, period, 2): the states at
      t = 0, T, ..., (period-1)T (``strobe[:, 0]`` is (x, v));
    - ``amplitude``, ``offset`` (n,): (max - min)/2 and (max + min)/2 of x over the orbit's
      period, sampled at every RK4 step (the definition of
      :func:`rayduff_kernels.amplitude_sweep`);
    - ``multipliers`` (n, 2) complex128: Floquet multipliers of the period-th iterate,
      largest modulus first; ``stable`` (n,) bool: both inside the unit circle;
    - ``newton_iterations`` (n,) int16: evaluations of the period map for the point;
    - ``step_error`` (n,): scaled distance between the point and the branch at half the RK4
      step (minimum-norm Newton estimate; NaN not checked); ``resolved`` (n,) int8: 1 below
      resolution_tol, 0 above, -1 not checked;
    - ``tangent`` (n, 3): unit tangent (scaled coordinates x, v/Omega_ref, parameter/scale);

    and ``bifurcations``, ``values_found`` (points at requested values): tuples of
    :class:`SpecialPoint` in arclength order; ``params``: every model parameter at the
    seed; ``steps_per_period``; ``stop_reason``: ``"bound"`` (reached an end of the range),
    ``"max_points"``, ``"step_too_small"``, ``"escaped"``, ``"closed_loop"`` or
    ``"bifurcation"`` (a kind named in ``stop_at``).
    """

    parameter: str
    period: int
    params: dict[str, float]
    steps_per_period: int
    s: np.ndarray
    values: np.ndarray
    x: np.ndarray
    v: np.ndarray
    strobe: np.ndarray
    amplitude: np.ndarray
    offset: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    newton_iterations: np.ndarray
    step_error: np.ndarray
    resolved: np.ndarray
    tangent: np.ndarray
    bifurcations: tuple[SpecialPoint, ...]
    values_found: tuple[SpecialPoint, ...]
    stop_reason: str

    def __len__(self) -> int:
        return int(self.s.size)

    def as_dict(self) -> dict[str, object]:
        """Every field; the arrays as they are, special points as lists of dicts."""
        return _as_dict(self, ("bifurcations", "values_found"))


@dataclass(frozen=True)
class BifurcationCurve:
    """A codimension-one bifurcation (``kind``) of period-``period`` orbits followed in two
    parameters ``parameters`` = (first, second); arrays of length n along arclength:

    - ``s`` (n,); ``values`` (n, 2): the two parameters;
    - ``x``, ``v`` (n,), ``strobe`` (n, period, 2), ``amplitude``, ``offset`` (n,):
      the critical orbit, as in :class:`Branch`;
    - ``multipliers`` (n, 2) complex; ``newton_iterations`` (n,) int16;
    - ``valid`` (n,) bool: the defining condition still describes that bifurcation
      (Neimark-Sacker: the multipliers are a complex pair; fold, period doubling: always);
    - ``step_error``, ``resolved`` (n,): the critical orbit's shift at half the RK4 step,
      as in :class:`Branch` (the bifurcation condition itself is not rechecked);

    ``values_found``: points at requested values of the second parameter;
    ``special_points``: codimension-two points located on the curve (so far the strong
    resonances ``resonance_1_1``, ``resonance_1_2`` where a Neimark-Sacker curve ends);
    ``stop_reason`` as in :class:`Branch` (``"invalid"``: the Neimark-Sacker pair became
    real, a strong resonance).
    """

    kind: str
    parameters: tuple[str, str]
    period: int
    params: dict[str, float]
    steps_per_period: int
    s: np.ndarray
    values: np.ndarray
    x: np.ndarray
    v: np.ndarray
    strobe: np.ndarray
    amplitude: np.ndarray
    offset: np.ndarray
    multipliers: np.ndarray
    newton_iterations: np.ndarray
    valid: np.ndarray
    step_error: np.ndarray
    resolved: np.ndarray
    values_found: tuple[SpecialPoint, ...]
    special_points: tuple[SpecialPoint, ...]
    stop_reason: str

    def __len__(self) -> int:
        return int(self.s.size)

    def as_dict(self) -> dict[str, object]:
        """Every field; the arrays as they are, special points as lists of dicts."""
        return _as_dict(self, ("values_found", "special_points"))


def _as_dict(track, point_fields: tuple[str, ...]) -> dict[str, object]:
    """Every field of ``track``; the fields named in ``point_fields`` (tuples of
    :class:`SpecialPoint`) as lists of dicts."""
    out = {}
    for f in fields(track):
        value = getattr(track, f.name)
        if f.name in point_fields:
            value = [{g.name: getattr(p, g.name) for g in fields(p)} for p in value]
        out[f.name] = value
    return out
