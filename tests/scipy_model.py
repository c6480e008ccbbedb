"""The model's vector field written out for scipy's integrators, from the equation, not from the
kernels: the independent reference of the kernel tests.

    x'' + eps*mu*(1 - x'^2)*x' + eps*beta*x'^2 + eps*k1*x'*x + eps*k2*x'^2*x
        + (gamma + alpha*cos(Omega*t))*x + lambda*x^3 = F*cos(Omega*t)

``rhs(p)``: (t, [x, v]) -> [x', v'] for a parameter dict ``p`` (the model's names);
``variational(p)``: the same with the variational equations, y = [x, v, M (2 x 2, row-major)].
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rhs", "variational"]


def rhs(p):
    """The model written out for scipy, independently of the kernels."""
    eps, mu, beta, k1, k2 = p["eps"], p["mu"], p["beta"], p["k1"], p["k2"]
    gamma, alpha, lam, F, W = p["gamma"], p["alpha"], p["lambda"], p["F"], p["Omega"]

    def f(t, y):
        x, v = y[0], y[1]
        c = math.cos(W * t)
        return [v, F * c - (eps * mu * (1 - v * v) * v + eps * beta * v * v + eps * k1 * v * x
                            + eps * k2 * v * v * x + (gamma + alpha * c) * x + lam * x ** 3)]
    return f


def variational(p):
    eps, mu, beta, k1, k2 = p["eps"], p["mu"], p["beta"], p["k1"], p["k2"]
    gamma, alpha, lam, W = p["gamma"], p["alpha"], p["lambda"], p["Omega"]
    f = rhs(p)

    def g(t, y):
        x, v = y[0], y[1]
        c = math.cos(W * t)
        ax = -(eps * k1 * v + eps * k2 * v * v + gamma + alpha * c + 3 * lam * x * x)
        av = -(eps * mu * (1 - 3 * v * v) + 2 * eps * beta * v + eps * k1 * x + 2 * eps * k2 * v * x)
        M = np.asarray(y[2:]).reshape(2, 2)
        J = np.array([[0.0, 1.0], [ax, av]])
        return np.concatenate([f(t, y[:2]), (J @ M).ravel()])
    return g
