"""Harmonic balance: every solution, checked against independent computations.

References inside the tests: the projections of the model's residual computed by quadrature
from rhs.acc (not from the HB formulas), a multistart fsolve on those projections, scipy's
DOP853, and closed forms for the linear limit.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from rayduff_kernels.harmonic_balance import harmonic_balance
from rayduff_kernels.model import resolve_fields
from rayduff_kernels.rhs import ROW, acc, coefficient_rows

FIG1 = dict(alpha=0.0, beta=0.5, k1=0.5, k2=0.5, mu=0.5, eps=1.0, Omega=1.0, **{"lambda": 1.0})


def point(params):
    _, table = resolve_fields(params)
    return coefficient_rows(table)[:, 0].copy(), float(table[ROW["Omega"], 0])


def projections(params, a, b, xi, n=128):
    """Mean, cos and sin projections of the residual x'' - acc(x, v, t) of the ansatz."""
    c, W = point(params)
    th = 2 * np.pi * np.arange(n) / n
    C, S = np.cos(th), np.sin(th)
    x = xi + a * C + b * S
    v = W * (-a * S + b * C)
    xdd = -W * W * (a * C + b * S)
    r = xdd - acc(x, v, C, *c)
    return np.array([r.mean(), 2 * (r * C).mean(), 2 * (r * S).mean()])


def simulate(params, y0, periods, average=20):
    """scipy DOP853: steady (max-min)/2, (max+min)/2 of x over the last `average` periods."""
    c, W = point(params)
    T = 2 * np.pi / W

    def f(t, y):
        return [y[1], acc(y[0], y[1], math.cos(W * t), *c)]

    def blowup(t, y):
        return 1e3 - max(abs(y[0]), abs(y[1]))

    blowup.terminal = True
    t_eval = np.linspace((periods - average) * T, periods * T, 200 * average + 1)
    sol = solve_ivp(f, (0, periods * T), y0, method="DOP853", rtol=1e-9, atol=1e-11,
                    t_eval=t_eval, events=blowup)
    if sol.status == 1:
        return math.nan, math.nan, True
    x = sol.y[0]
    return 0.5 * (x.max() - x.min()), 0.5 * (x.max() + x.min()), False


def solutions(out, i=0):
    ok = ~np.isnan(out["A"][i])
    return [dict(A=A, xi=xi, phase=ph, stable=s, floquet=fl, shot=sh) for A, xi, ph, s, fl, sh in zip(
        out["A"][i][ok], out["xi"][i][ok], out["phase"][i][ok], out["stable"][i][ok],
        out["floquet"][i][ok], out["shooting_converged"][i][ok])]


def test_gamma_plus_one_agrees_with_simulation():
    params = {**FIG1, "gamma": 1.0}
    out = harmonic_balance(params, "F", [0.2226])
    assert set(out) >= {"A", "xi", "phase", "stable", "floquet"}
    assert all(v.shape == (1, 8) for v in out.values())
    stable = [s for s in solutions(out) if s["stable"]]
    assert len(stable) == 1
    s = stable[0]
    # notes: the HB branch through A = 0.5 needs F = 0.2226, offset -0.043
    assert abs(s["A"] - 0.5) < 1e-3 and abs(s["xi"] + 0.043) < 1e-3
    A_sim, xi_sim, escaped = simulate({**params, "F": 0.2226}, [0.0, 0.0], periods=200)
    assert not escaped
    assert abs(s["A"] - A_sim) <= 0.03 * A_sim
    assert abs(A_sim - 0.512) < 2e-3  # the notes' simulation


@pytest.mark.parametrize("alpha, F", [(0.0, 0.1), (0.0, 0.7), (0.3, 0.15), (0.3, 0.6)])
def test_every_solution_solves_the_projected_equations(alpha, F):
    params = {**FIG1, "gamma": -1.0, "alpha": alpha}
    out = harmonic_balance(params, "F", [F])
    sols = solutions(out)
    assert sols and np.all(np.diff([s["A"] for s in sols]) >= 0)
    for s in sols:
        a, b = s["A"] * math.cos(s["phase"]), s["A"] * math.sin(s["phase"])
        assert np.max(np.abs(projections({**params, "F": F}, a, b, s["xi"]))) < 1e-9


@pytest.mark.parametrize("alpha, F", [(0.0, 0.1), (0.3, 0.15)])
def test_all_solutions_found_against_multistart(alpha, F):
    params = {**FIG1, "gamma": -1.0, "alpha": alpha, "F": F}
    found = []
    for a in np.linspace(-2, 2, 7):
        for b in np.linspace(-2, 2, 7):
            for xi in np.linspace(-1.5, 1.5, 7):
                z, _, ier, _ = fsolve(lambda z: projections(params, *z, n=64), [a, b, xi], full_output=True, xtol=1e-13)
                if ier == 1 and np.max(np.abs(projections(params, *z))) < 1e-10:
                    key = (math.hypot(z[0], z[1]), z[2])
                    if not any(abs(key[0] - k[0]) + abs(key[1] - k[1]) < 1e-6 for k in found):
                        found.append(key)
    out = harmonic_balance({k: v for k, v in params.items() if k != "F"}, "F", [F])
    got = sorted((s["A"], s["xi"]) for s in solutions(out))
    assert len(got) == len(found) >= 3
    for (A, xi), (A2, xi2) in zip(got, sorted(found)):
        assert abs(A - A2) < 1e-6 and abs(xi - xi2) < 1e-6


def test_gamma_minus_one_has_coexisting_branches():
    params = {**FIG1, "gamma": -1.0}
    F_low = np.linspace(0.05, 0.2, 4)
    out = harmonic_balance(params, "F", F_low)
    for i in range(F_low.size):
        xis = [s["xi"] for s in solutions(out, i)]
        assert len(xis) >= 3
        assert any(abs(x - 1) < 0.1 for x in xis) and any(abs(x + 1) < 0.1 for x in xis)
    F_high = np.linspace(0.6, 0.8, 3)
    out = harmonic_balance(params, "F", F_high)
    for i in range(F_high.size):
        sols = solutions(out, i)
        assert any(s["xi"] > 0.3 and s["A"] < 1 for s in sols)       # in-well, x > 0
        assert any(s["xi"] < -0.3 and s["A"] < 1 for s in sols)      # in-well, x < 0
        assert any(s["xi"] - s["A"] < -1 and s["xi"] + s["A"] > 1 for s in sols)  # cross-well


def test_stable_stays_unstable_leaves():
    params = {**FIG1, "gamma": -1.0}
    F = 0.2
    sols = solutions(harmonic_balance(params, "F", [F]))
    W = 1.0
    checked = {"stable": 0, "unstable": 0}
    for s in sols:
        if not s["shot"] or s["A"] > 0.5:
            continue
        a, b = s["A"] * math.cos(s["phase"]), s["A"] * math.sin(s["phase"])
        A_sim, xi_sim, escaped = simulate({**params, "F": F}, [s["xi"] + a, W * b], periods=150)
        if s["stable"]:
            checked["stable"] += 1
            assert not escaped and abs(A_sim - s["A"]) < 0.05 * s["A"] and abs(xi_sim - s["xi"]) < 0.02
        else:
            checked["unstable"] += 1
            assert escaped or abs(xi_sim - s["xi"]) > 0.3 or abs(A_sim - s["A"]) > 0.3 * s["A"]
    assert checked["stable"] >= 1 and checked["unstable"] >= 2


def test_linear_limit_against_closed_form():
    # lambda = beta = k1 = k2 = alpha = 0, tiny forcing: the cubic part of the damping is
    # negligible and A = F/sqrt((gamma - W^2)^2 + (eps*mu*W)^2), tan(phase) = eps*mu*W/(gamma - W^2).
    params = dict(eps=1.0, mu=0.1, beta=0.0, k1=0.0, k2=0.0, alpha=0.0, gamma=2.0, F=1e-4, **{"lambda": 0.0})
    W = np.array([0.5, 1.0, 1.4, 2.0])
    out = harmonic_balance(params, "Omega", W)
    A_exact = 1e-4 / np.sqrt((2.0 - W**2) ** 2 + (0.1 * W) ** 2)
    np.testing.assert_allclose(out["A"][:, 0], A_exact, rtol=1e-6)
    np.testing.assert_allclose(out["phase"][:, 0], np.arctan2(0.1 * W, 2.0 - W**2), atol=1e-6)
    np.testing.assert_allclose(out["xi"][:, 0], 0.0, atol=1e-12)
    assert np.all(np.isnan(out["A"][:, 1:]))
    # the linear damped oscillator's multipliers: |mu| = exp(-eps*mu*T/2)
    np.testing.assert_allclose(out["floquet"][:, 0], np.exp(-0.05 * 2 * np.pi / W), rtol=1e-5)
    assert np.all(out["stable"][:, 0])


def test_unforced_equilibria():
    # F = 0, alpha = 0: A = 0 at the equilibria xi = 0, +-sqrt(-gamma/lambda)
    out = harmonic_balance({**FIG1, "gamma": -1.0}, "F", [0.0])
    xis = sorted(s["xi"] for s in solutions(out) if s["A"] == 0.0)
    np.testing.assert_allclose(xis, [-1.0, 0.0, 1.0], atol=1e-12)
    out = harmonic_balance({**FIG1, "gamma": 1.0}, "F", [0.0])
    (s,) = solutions(out)
    assert s["A"] == 0 and abs(s["xi"]) < 1e-12 and s["stable"]
    assert abs(s["floquet"] - math.exp(-0.25 * 2 * math.pi)) < 1e-6  # linearisation at x = 0


@pytest.mark.parametrize(
    "params, axis, values, field",
    [
        ({}, "nonsense", [1.0], "'nonsense'"),
        ({}, "F", [1.0, np.nan], "'F'"),
        ({}, "Omega", [1.0, -1.0], "'Omega'"),
        ({"mu": np.nan}, "F", [1.0], "'mu'"),
        ({"mu": [1.0, 2.0]}, "F", [1.0], "'mu'"),
        ({"F": 1.0}, "F", [1.0], "'F'"),
        ({}, "F", [[1.0]], "'F'"),
        ({}, "x0", [1.0], "'x0'"),
    ],
)
def test_bad_input_names_the_field(params, axis, values, field):
    with pytest.raises(ValueError, match=field):
        harmonic_balance(params, axis, values)
