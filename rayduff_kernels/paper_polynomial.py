"""The paper's printed amplitude polynomial, Eq. (8) with coefficients Eq. (9), as printed.

THIS IS THE PAPER'S EQUATION, NOT A CONSEQUENCE OF THE HARMONIC-BALANCE ANSATZ: the printed
Eqs. (2), (3) and (6) contain misprints (``../shared/notes/harmonic-balance.md``), so the
degree-10 polynomial does not follow from the ansatz. It is what the paper plotted, and is
offered only to reproduce its Figs. 1-6 side by side with :mod:`rayduff_kernels.harmonic_balance`
(the correct first-order solution). F0 of the paper is the forcing amplitude F.

DESIGN CHOICE: the paper solves Eq. (8) by Newton-Raphson, which finds one root from one
guess; here every root is computed (companion-matrix eigenvalues, :func:`numpy.roots`) and
the real positive ones are kept, so every branch the polynomial has is shown.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from .harmonic_balance import validate_axis
from .model import resolve_fields
from .rhs import ROW
from .validation import InputError, Option

__all__ = ["paper_coefficients", "paper_polynomial", "MAX_ROOTS"]

#: The keyword option of :func:`paper_polynomial` (the amplitude kind offers it too).
MAX_ROOTS = Option("max_roots", "integer", 10, "most real positive roots of the paper's polynomial kept per value",
                   minimum=1, maximum=64)

_IMAG_TOL = 1e-7  # |Im root| <= _IMAG_TOL*(1 + |root|) counts as real


def _coefficients_from_row(t: np.ndarray) -> np.ndarray:
    eps, mu, beta, k1, k2 = t[ROW["eps"]], t[ROW["mu"]], t[ROW["beta"]], t[ROW["k1"]], t[ROW["k2"]]
    gamma, alpha, lam, F0, W = t[ROW["gamma"]], t[ROW["alpha"]], t[ROW["lambda"]], t[ROW["F"]], t[ROW["Omega"]]
    S = eps * k2 * W**2 + 3.0 * lam  # the recurring (eps*k2*Omega^2 + 3*lambda)
    # Eq. (9), letter by letter as printed.
    a = -(1.0 / 8.0) * S**2
    b = (1.0 / 4.0) * eps * beta * W**2 * S
    c = -(1.0 / 4.0) * (3.0 * gamma - 2.0 * W**2) * S
    d = (1.0 / 2.0) * eps * beta * W**2 * (gamma + alpha)
    e = (1.0 / 2.0) * alpha**2 - gamma * (gamma - W**2)
    f = -(3.0 / 8.0) * eps * mu * W**2 * S
    g = (1.0 / 2.0) * (eps * mu * W * S - (3.0 / 2.0) * eps * mu * gamma * W**2 - eps**2 * beta * k1 * W**3)
    h = -(1.0 / 2.0) * eps**2 * alpha * k1 * W
    i = eps * mu * gamma * W
    j = -(1.0 / 4.0) * F0**2 * S**2
    k = gamma * F0**2 * S
    l = -(F0**2) * gamma**2
    # Eq. (8) as printed (including "2ed + 2be" of the A^5 term), powers A^10 ... A^0.
    return np.array([
        a**2 + f**2,
        2 * a * b,
        b**2 + 2 * a * c + 2 * f * g,
        2 * b * c + 2 * a * d + 2 * f * h,
        c**2 + 2 * b * d + 2 * a * e + 2 * f * i + g**2,
        2 * e * d + 2 * b * e + 2 * g * h,
        d**2 + j + h**2 + 2 * c * e + 2 * g * i,
        2 * d * e + 2 * h * i,
        e**2 + i**2 + k,
        0.0,
        l,
    ])


def paper_coefficients(params: Mapping | None = None) -> np.ndarray:
    """The 11 coefficients of the paper's Eq. (8), highest power of A first (A^10 .. A^0),
    from Eq. (9) exactly as printed, with F0 = F; ``params`` scalars by public name
    (missing ones take the defaults). Dimensionless; float64, shape (11,).
    """
    shape, table = resolve_fields(params)
    if shape != ():
        raise InputError(("parameters",), "paper_coefficients takes scalars; use paper_polynomial for an axis")
    return _coefficients_from_row(table[:, 0])


def paper_polynomial(params: Mapping, axis: str, values, *, max_roots: int = MAX_ROOTS.default) -> dict[str, np.ndarray]:
    """Real positive roots A of the paper's printed Eq. (8)-(9) along one parameter axis.

    The paper's equation, labelled as such (see the module notes: it does not follow from
    the ansatz). ``params``: fixed scalars by public name; ``axis``: the varied parameter;
    ``values``: 1-D, length n. Returns ``{"A": (n, max_roots)}``, roots ascending, NaN
    padded, dimensionless. Raises ``ValueError`` naming the field for bad input.
    """
    max_roots = MAX_ROOTS.check(max_roots)
    vals, table = validate_axis(params, axis, values, what="the paper's polynomial")
    out = np.full((vals.size, int(max_roots)), np.nan)
    for n in range(vals.size):
        coeffs = _coefficients_from_row(table[:, n])
        if not np.any(coeffs != 0.0):
            continue
        r = np.roots(coeffs)
        r = np.sort(r[(np.abs(r.imag) <= _IMAG_TOL * (1.0 + np.abs(r))) & (r.real > 0)].real)
        r = r[: out.shape[1]]
        out[n, : r.size] = r
    return {"A": out}
