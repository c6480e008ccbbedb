"""The symmetric double well of the attractor tests, integrated by scipy's DOP853: the reference.

    x'' + 0.25*(1 - x'^2)*x' - x + x^3 = F*cos(1.2*t)

(the model at eps = 1, mu = 0.25, gamma = -1, lambda = 1, Omega = 1.2, every other term 0),
written here from the equation, not from the kernels, so that tests compare the kernels with an
independent integration. ``cycle_point`` finds a period-1 orbit by Newton's method on DOP853's
period map (the variational equations give the monodromy matrix) and returns its Floquet
multipliers.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["WELLS", "OMEGA", "T", "rhs", "var", "cycle_point"]

#: The model's parameters for this oscillator (F given by each test).
WELLS = {"eps": 1.0, "mu": 0.25, "beta": 0.0, "k1": 0.0, "k2": 0.0, "gamma": -1.0, "alpha": 0.0, "lambda": 1.0,
         "Omega": 1.2}
OMEGA = WELLS["Omega"]
#: The forcing period 2 pi / Omega.
T = 2 * math.pi / OMEGA


def rhs(F: float):
    """The vector field (t, [x, v]) -> [x', v'] at forcing amplitude F."""
    def f(t, y):
        x, v = y[0], y[1]
        return [v, F * math.cos(OMEGA * t) - 0.25 * (1 - v * v) * v + x - x ** 3]
    return f


def var(F: float):
    """The vector field with the variational equations: y = [x, v, M (2 x 2, row-major)]."""
    f = rhs(F)

    def g(t, y):
        x, v = y[0], y[1]
        M = np.asarray(y[2:]).reshape(2, 2)
        J = np.array([[0.0, 1.0], [1 - 3 * x * x, -0.25 * (1 - 3 * v * v)]])
        return np.concatenate([f(t, y[:2]), (J @ M).ravel()])
    return g


def cycle_point(F: float, z, *, iterations: int = 10, rtol: float = 1e-12, atol: float = 1e-13):
    """Newton on DOP853's period map from z (x, v): the period-1 point (shape (2,)) and the two
    Floquet multipliers; asserts that it converged (|P(z) - z| < 1e-8)."""
    z = np.asarray(z, dtype=float).copy()
    g = var(F)
    for _ in range(iterations):
        s = solve_ivp(g, (0, T), np.concatenate([z, np.eye(2).ravel()]), method="DOP853", rtol=rtol, atol=atol)
        Pz, M = s.y[:2, -1], s.y[2:, -1].reshape(2, 2)
        z = z - np.linalg.solve(M - np.eye(2), Pz - z)
    assert np.abs(Pz - z).max() < 1e-8
    return z, np.linalg.eigvals(M)
