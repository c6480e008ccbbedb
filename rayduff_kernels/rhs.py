"""The right-hand side of the model and its Jacobian, as small numba functions.

The state is (x, v) with v = x'. The equation of :mod:`rayduff_kernels.model` is written as
v' = a(x, v, t). Every kernel calls these functions; none spells the equation again.

Coefficients travel as a small tuple-like set of scalars, ``em = eps*mu, eb = eps*beta,
ek1 = eps*k1, ek2 = eps*k2, g = gamma, al = alpha, lam = lambda, F``, precomputed once per
trajectory (:func:`coefficient_rows`), and ``c = cos(Omega*t)`` is passed in by the caller:
the kernels read it from a per-period table so no transcendental function runs in the
inner loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .model import FIELD_NAMES

__all__ = ["acc", "dadx", "dadv", "jac_coefficients", "jac_x", "jac_v", "stiffness", "coefficient_rows", "N_COEFFS", "ROW"]

#: Row of each field in the table built by :func:`rayduff_kernels.model.resolve_fields`.
ROW = {name: i for i, name in enumerate(FIELD_NAMES)}
N_COEFFS = 8  # em, eb, ek1, ek2, g, al, lam, F


@njit
def acc(x, v, c, em, eb, ek1, ek2, g, al, lam, F):
    """a(x, v, t) = x'' from the model, with c = cos(Omega*t)."""
    v2 = v * v
    return c * (F - al * x) - x * (g + lam * x * x + ek1 * v + ek2 * v2) - v * (em * (1.0 - v2) + eb * v)


@njit
def dadx(x, v, c, em, eb, ek1, ek2, g, al, lam):
    """∂a/∂x."""
    return jac_x(x, v, c, ek1, ek2, g, al, jac_coefficients(em, eb, ek2, lam)[3])


@njit
def dadv(x, v, em, eb, ek1, ek2):
    """∂a/∂v, which is also the divergence of the flow (x, v) -> (v, a)."""
    em3, eb2, ek2_2, _ = jac_coefficients(em, eb, ek2, 0.0)  # lambda does not enter ∂a/∂v
    return jac_v(x, v, em, em3, eb2, ek1, ek2_2)


@njit
def jac_coefficients(em, eb, ek2, lam):
    """The products of two coefficients that :func:`jac_x` and :func:`jac_v` take: (3 eps*mu,
    2 eps*beta, 2 eps*k2, 3 lambda). The one spelling of them for :func:`dadx`, :func:`dadv` and
    the step loops' Jacobian rows (:func:`.lanes.fill_step_rows`), which must agree bit for bit."""
    return 3.0 * em, 2.0 * eb, 2.0 * ek2, 3.0 * lam


@njit
def jac_x(x, v, c, ek1, ek2, g, al, lam3):
    """∂a/∂x with ``lam3`` = 3 lambda.

    DESIGN CHOICE: factored (Horner in v) and with the products of two coefficients taken as
    inputs, so the tangent loops compute it in 5 operations, :func:`jac_v` in 4, not 7 and 9
    (issue 20: one tangent vector costs the lockstep loop 20 -> 13 floating-point operations per
    RK4 stage; micro-benchmark, 64 lanes with the error estimate, 113-117 -> 131-136 Msteps/s).
    Every caller takes these two (:func:`dadx`, :func:`dadv` call them), so every tangent in the
    package is the same function of the state."""
    return -(g + al * c + v * (ek1 + ek2 * v) + lam3 * x * x)


@njit
def jac_v(x, v, em, em3, eb2, ek1, ek2_2):
    """∂a/∂v with ``em3`` = 3 eps mu, ``eb2`` = 2 eps beta, ``ek2_2`` = 2 eps k2."""
    return -(em + v * (eb2 - em3 * v) + x * (ek1 + ek2_2 * v))


@njit
def stiffness(ax, av, em, eb, ek1, ek2, g, al, lam):
    """An upper bound of the local rate max(|∂a/∂v|, sqrt|∂a/∂x|) for |x| <= ax, |v| <= av.

    h * stiffness(...) is the dimensionless step the RK4 accuracy control compares with its
    threshold (RK4 loses accuracy as h*rate approaches 1 and stability near 2.8).
    """
    rv = abs(em) * (1.0 + 3.0 * av * av) + 2.0 * abs(eb) * av + abs(ek1) * ax + 2.0 * abs(ek2) * av * ax
    rx = abs(ek1) * av + abs(ek2) * av * av + abs(g) + abs(al) + 3.0 * abs(lam) * ax * ax
    rx = np.sqrt(rx)
    return rv if rv > rx else rx


def coefficient_rows(table: np.ndarray) -> np.ndarray:
    """Per-trajectory coefficients ``(N_COEFFS, n)`` from a field table ``(len(FIELDS), n)``."""
    eps = table[ROW["eps"]]
    out = np.empty((N_COEFFS, table.shape[1]), dtype=np.float64)
    out[0] = eps * table[ROW["mu"]]
    out[1] = eps * table[ROW["beta"]]
    out[2] = eps * table[ROW["k1"]]
    out[3] = eps * table[ROW["k2"]]
    out[4] = table[ROW["gamma"]]
    out[5] = table[ROW["alpha"]]
    out[6] = table[ROW["lambda"]]
    out[7] = table[ROW["F"]]
    return out
