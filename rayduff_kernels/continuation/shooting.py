"""Shooting for period-p orbits: the p-th iterate of the period map as a function of the
state and of free parameters, its exact derivatives, and the Newton corrector.

An orbit of period p (in forcing periods T = 2*pi/Omega) is a zero of
G(z, lam) = Phi^p(z; lam) - z, z = (x, v) at t = 0 (mod T). Phi^p and its derivatives
dPhi^p/dz (the monodromy matrix) and dPhi^p/dlam come from one pass of
:func:`rayduff_kernels.single.period_map_tangents` (forward-mode derivatives of the same
RK4 stages): exact for the discrete map, so Newton converges quadratically.

Unknowns travel as one vector u = (x, v, lam_1, ..., lam_k) (unscaled). Norms, tangents
and arclength use the scaled vector S*u, S = diag(1, 1/Omega_ref, 1/scale, ...), so that x,
v/Omega and the parameters count alike (:attr:`OrbitProblem.scale`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from ..model import FIELD_NAMES, PARAMETERS, get_field, resolve_fields
from ..rhs import coefficient_rows
from ..single import N_DIRECTION, advance, period_map_tangents

__all__ = ["OrbitProblem", "Evaluation", "NewtonResult", "newton", "full_params", "steps_for"]

_MODEL = tuple(p.name for p in PARAMETERS)


def full_params(params: Mapping | None, *, what: str = "params") -> dict[str, float]:
    """Every model parameter (public names) as a float: ``params`` (scalars) over the defaults.

    Initial conditions (``x0``, ``v0``) are refused: an orbit's state is an unknown here.
    Raises ``ValueError`` naming the field for an unknown name, a non-scalar, NaN or a
    non-positive Omega.
    """
    if params is not None and not isinstance(params, Mapping):
        raise ValueError(f"{what!r}: must be a mapping of parameter names to numbers")
    out: dict[str, float] = {}
    for key, value in dict(params or {}).items():
        name = get_field(key).name
        if name in ("x0", "v0"):
            raise ValueError(f"{name!r}: an initial condition is not a parameter of a periodic orbit "
                             "(give the state to the seed)")
        if name in out:
            raise ValueError(f"{name!r}: given twice (as 'lambda' and 'lam')")
        if np.ndim(value) != 0:
            raise ValueError(f"{name!r}: must be a scalar")
        out[name] = value
    resolve_fields(out)  # names the field of a non-numeric, non-finite or non-positive value
    return {name: float(out.get(name, get_field(name).default)) for name in _MODEL}


def steps_for(omega_min: float, options) -> int:
    """RK4 steps per period for a branch whose smallest Omega is ``omega_min``."""
    if options.steps_per_period:
        return int(options.steps_per_period)
    T = 2.0 * math.pi / omega_min
    return int(max(options.min_steps_per_period, math.ceil(T / options.max_step - 1e-9)))


@dataclass
class Evaluation:
    """One pass of the p-th iterate at u = (x, v, lam...): residual ``r`` = Phi^p(z) - z (2,),
    ``jac`` (2, 2 + k) = [M - I | dPhi^p/dlam] (unscaled), ``M`` (2, 2) the monodromy matrix
    of the p-th iterate, ``strobe`` (p, 2) the states at t = 0, T, ..., (p-1)T, ``xmin``,
    ``xmax`` the extremes of x over the p periods (every RK4 step)."""

    u: np.ndarray
    r: np.ndarray
    jac: np.ndarray
    M: np.ndarray
    strobe: np.ndarray
    xmin: float
    xmax: float


class OrbitProblem:
    """Period-``period`` shooting at parameters ``params`` with ``free`` parameters unknown.

    ``params``: every model parameter (:func:`full_params`); ``free``: names of the k free
    parameters (0, 1 or 2); ``n_steps``: RK4 steps per forcing period; ``omega_ref``,
    ``scales``: the scaling of v and of each free parameter in norms (see the module notes).
    """

    def __init__(self, params: Mapping[str, float], free: Sequence[str], period: int, n_steps: int,
                 radius: float, *, omega_ref: float | None = None, scales: Sequence[float] | None = None):
        self.params = dict(params)
        self.free = tuple(get_field(f).name for f in free)
        self.period = int(period)
        self.n_steps = int(n_steps)
        self.radius = float(radius)
        self.k = len(self.free)
        self.omega_ref = float(omega_ref if omega_ref is not None else self.params["Omega"])
        scales = [1.0] * self.k if scales is None else list(scales)
        self.scale = np.array([1.0, 1.0 / self.omega_ref, *(1.0 / s for s in scales)])
        self._omega_index = self.free.index("Omega") if "Omega" in self.free else -1
        self._build_coefficients()

    # -- coefficients as a multilinear function of the free parameters -----------------------
    def _coeffs_at(self, lam: Sequence[float]) -> np.ndarray:
        values = dict(self.params)
        values.update(zip(self.free, lam))
        table = np.array([[values.get(n, 0.0)] for n in FIELD_NAMES])
        return coefficient_rows(table)[:, 0]

    def _build_coefficients(self) -> None:
        """DESIGN CHOICE: every coefficient (eps*mu, ..., F) is a product of distinct fields, so
        it is multilinear in the free parameters: c(lam) = c00 + sum_i lam_i*d_i (+ lam_1*lam_2*d_12).
        The pieces are read off :func:`rhs.coefficient_rows` (the model's one mapping) at 0/1
        corners, and the identity is checked at a generic point, so evaluating the coefficients
        and their exact derivatives costs a few flops per evaluation."""
        k = self.k
        corners = {}
        for bits in range(1 << k):
            lam = [float((bits >> i) & 1) for i in range(k)]
            corners[bits] = self._coeffs_at(lam)
        self._c00 = corners[0]
        self._d = [corners[1 << i] - corners[0] for i in range(k)]
        self._d12 = corners[3] - corners[1] - corners[2] + corners[0] if k == 2 else None
        self._constant_dirs = None
        self._constant_dirs = self._directions([0.0] * k) if self._d12 is None else None
        probe = [0.37 + 0.11 * i for i in range(k)]
        if not np.allclose(self._coeffs(probe), self._coeffs_at(probe), rtol=1e-12, atol=1e-14):
            raise RuntimeError("rhs.coefficient_rows is no longer multilinear in the parameters")

    def _coeffs(self, lam: Sequence[float]) -> np.ndarray:
        c = self._c00.copy()
        for i in range(self.k):
            c += lam[i] * self._d[i]
        if self._d12 is not None:
            c += lam[0] * lam[1] * self._d12
        return c

    def _directions(self, lam: Sequence[float]) -> np.ndarray:
        if self._d12 is None and self._constant_dirs is not None:
            return self._constant_dirs
        dirs = np.zeros((self.k, N_DIRECTION))
        for i in range(self.k):
            dirs[i, :8] = self._d[i]
            if self._d12 is not None:
                dirs[i, :8] += lam[1 - i] * self._d12
        if self._omega_index >= 0:
            dirs[self._omega_index, 8] = 1.0
        return dirs

    def omega(self, lam: Sequence[float]) -> float:
        return float(lam[self._omega_index]) if self._omega_index >= 0 else self.params["Omega"]

    def params_at(self, u: np.ndarray) -> dict[str, float]:
        """Every model parameter at the point u (the free ones from u)."""
        out = dict(self.params)
        out.update({n: float(val) for n, val in zip(self.free, u[2:])})
        return out

    def with_period(self, period: int) -> "OrbitProblem":
        return OrbitProblem(self.params, self.free, period, self.n_steps, self.radius, omega_ref=self.omega_ref,
                            scales=list(1.0 / self.scale[2:]))

    def with_steps(self, n_steps: int) -> "OrbitProblem":
        return OrbitProblem(self.params, self.free, self.period, n_steps, self.radius, omega_ref=self.omega_ref,
                            scales=list(1.0 / self.scale[2:]))

    def with_free(self, free: Sequence[str], params: Mapping[str, float], scales: Sequence[float]) -> "OrbitProblem":
        return OrbitProblem(params, free, self.period, self.n_steps, self.radius, omega_ref=self.omega_ref,
                            scales=scales)

    # -- evaluation ---------------------------------------------------------------------
    def evaluate(self, u: np.ndarray, *, derivatives: bool = True) -> Evaluation | None:
        """The p-th iterate at u (None if it escaped or Omega left (0, inf)); with
        ``derivatives`` False only the monodromy columns are computed."""
        lam = u[2:]
        W = self.omega(lam)
        if not (W > 0.0) or not np.all(np.isfinite(u)):
            return None
        dirs = self._directions(lam) if derivatives else np.zeros((0, N_DIRECTION))
        x1, v1, tan, strobe, xmin, xmax, escaped = period_map_tangents(
            float(u[0]), float(u[1]), self._coeffs(lam), W, self.n_steps, self.period, self.radius, dirs)
        if escaped:
            return None
        M = tan[:, :2].copy()
        jac = tan.copy()
        jac[0, 0] -= 1.0
        jac[1, 1] -= 1.0
        return Evaluation(u=u.copy(), r=np.array([x1 - u[0], v1 - u[1]]), jac=jac, M=M, strobe=strobe,
                          xmin=float(xmin), xmax=float(xmax))

    def fine_residual(self, u: np.ndarray) -> np.ndarray | None:
        """Phi^p(z) - z at twice the steps per period (the half-step resolution check)."""
        lam = u[2:]
        x1, v1, escaped = advance(float(u[0]), float(u[1]), self._coeffs(lam), self.omega(lam), 2 * self.n_steps,
                                  self.period, self.radius)
        return None if escaped else np.array([x1 - u[0], v1 - u[1]])

    def residual_norm(self, ev: Evaluation) -> float:
        """|S r|_inf / (1 + |S z|_inf): the scaled, relative shooting residual."""
        s1 = self.scale[1]
        r = max(abs(ev.r[0]), abs(ev.r[1]) * s1)
        return float(r / (1.0 + max(abs(ev.u[0]), abs(ev.u[1]) * s1)))


@dataclass
class NewtonResult:
    u: np.ndarray
    evaluation: Evaluation
    iterations: int          # evaluations of the p-th iterate, the accepted one included


#: extra equations: f(u, ev) -> (values (q,), gradient rows (q, d) with respect to unscaled u)
Extra = Callable[[np.ndarray, Evaluation], tuple[np.ndarray, np.ndarray]]


def newton(problem: OrbitProblem, u: np.ndarray, *, A: np.ndarray | None = None, b: np.ndarray | None = None,
           extra: Extra | None = None, extra_tol: float = 0.0, tol: float, max_iter: int,
           max_step: float = math.inf) -> NewtonResult | None:
    """Newton on G(u) = 0, extra(u) = 0 and the linear constraints A @ (S u) = b.

    ``A`` (c, d) and ``b`` (c,) are in scaled coordinates; the counts must close the system
    (2 + q + c = d). Accepted when the scaled residual is below ``tol`` (relative, see
    :meth:`OrbitProblem.residual_norm`), every extra equation below ``extra_tol`` in absolute
    value and the constraints hold; the accepted point's own evaluation is returned (so its
    monodromy matrix belongs to it). A step longer than ``max_step`` (scaled) is shortened to
    it. Returns None on escape, a singular system or no convergence in ``max_iter`` steps.
    """
    S = problem.scale
    d = S.size
    closing = 2 + (0 if A is None else A.shape[0])
    u = np.asarray(u, dtype=np.float64).copy()
    scale_rows = S[:2, None] / S[None, :]   # G's rows in scaled unknowns, scaled like S z
    J = np.empty((d, d))
    F = np.empty(d)
    for it in range(1, max_iter + 2):
        ev = problem.evaluate(u)
        if ev is None:
            return None
        ok = problem.residual_norm(ev) <= tol
        J[:2] = ev.jac * scale_rows
        F[:2] = ev.r * S[:2]
        row = 2
        if extra is not None:
            ev_vals, ev_grad = extra(u, ev)
            q = ev_vals.size
            J[2:2 + q] = ev_grad / S[None, :]
            F[2:2 + q] = ev_vals
            row += q
            if it == 1 and closing + q != d:
                raise RuntimeError(f"newton: {closing + q} equations for {d} unknowns")
            ok = ok and bool(np.all(np.abs(ev_vals) <= extra_tol))
        if it == 1 and extra is None and closing != d:
            raise RuntimeError(f"newton: {closing} equations for {d} unknowns")
        su = S * u
        if A is not None:
            cval = A @ su - b
            J[row:] = A
            F[row:] = cval
            ok = ok and bool(np.all(np.abs(cval) <= 1e-12 * (1.0 + np.max(np.abs(su)))))
        if ok:
            return NewtonResult(u=u, evaluation=ev, iterations=it)
        if it > max_iter:
            return None
        try:
            step = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(step)):
            return None
        size = float(np.linalg.norm(step))
        if size > max_step:
            step *= max_step / size
        u = (su + step) / S
    return None
