"""Integration accuracy of rayduff_kernels against analytic results and an independent integrator."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rayduff_kernels as rk

LINEAR = {"lambda": 0.0, "beta": 0.0, "k1": 0.0, "k2": 0.0, "alpha": 0.0}


def _rhs(p):
    """The model's right-hand side written out independently of the kernels, for scipy."""
    eps, mu, beta, k1, k2 = p["eps"], p["mu"], p["beta"], p["k1"], p["k2"]
    gamma, alpha, lam, F, W = p["gamma"], p["alpha"], p["lambda"], p["F"], p["Omega"]

    def f(t, y):
        x, v = y
        c = np.cos(W * t)
        return [v, F * c - (eps * mu * (1 - v * v) * v + eps * beta * v * v + eps * k1 * v * x
                            + eps * k2 * v * v * x + (gamma + alpha * c) * x + lam * x ** 3)]
    return f


def _full(**kw):
    p = dict(rk.DEFAULTS)
    p.update(kw)
    return p


def test_unforced_linear_damped_exponents_are_minus_eps_mu_over_two():
    p = _full(eps=1.0, mu=0.1, gamma=1.0, F=0.0, Omega=1.0, x0=1e-4, v0=0.0, **LINEAR)
    r = rk.simulate(p, {"transient_periods": 0, "warmup_periods": 0, "periods": 1000, "samples": 10,
                        "check": "none"})
    expected = -p["eps"] * p["mu"] / 2
    assert abs(r["lle"] - expected) < 1e-4
    assert abs(r["lle2"] - expected) < 1e-4


def test_forced_linear_stroboscopic_amplitude():
    p = _full(eps=1.0, mu=0.2, gamma=1.0, F=1e-3, Omega=1.3, x0=0.0, v0=0.0, **LINEAR)
    # duration fixed: a 1e-3 response needs a transient far below the adaptive settling tolerance
    r = rk.simulate(p, {"transient_periods": 300, "periods": 20, "samples": 20, "check": "none", "duration": "fixed"},
                    tangents=0)
    W = p["Omega"]
    amplitude = np.hypot(r["x"], r["v"] / W)  # x(nT) = A cos(phi), v(nT) = A W sin(phi)
    exact = p["F"] / np.sqrt((p["gamma"] - W ** 2) ** 2 + (p["eps"] * p["mu"] * W) ** 2)
    np.testing.assert_allclose(amplitude, exact, rtol=1e-3)


def test_rk4_error_falls_sixteenfold_when_the_step_halves():
    p = _full(eps=1.0, mu=0.1, beta=0.1, k1=0.1, k2=0.1, gamma=1.0, alpha=0.2, F=0.3, Omega=1.0,
              x0=0.5, v0=0.0, **{"lambda": 0.5})
    periods = 5
    ref = solve_ivp(_rhs(p), (0, periods * 2 * np.pi), [p["x0"], p["v0"]], method="DOP853",
                    rtol=1e-13, atol=1e-13).y[:, -1]
    errors = []
    for N in (256, 512):  # the asymptotic regime of this orbit (ratios 12, 13, 14.5, 15.3 from N=32 up)
        r = rk.simulate(p, {"transient_periods": 0, "periods": periods, "samples": 1, "max_step": 10.0,
                            "min_steps_per_period": N, "check": "none", "duration": "fixed"}, tangents=0)
        assert int(r["steps_per_period"]) == N and int(r["refinement"]) == 1
        errors.append(np.hypot(r["x"][-1] - ref[0], r["v"][-1] - ref[1]))
    assert 14.0 <= errors[0] / errors[1] <= 18.0


def test_undamped_duffing_energy_drift_is_fourth_order():
    p = _full(mu=0.0, F=0.0, gamma=1.0, Omega=1.0, x0=1.0, v0=0.0, **dict(LINEAR, **{"lambda": 1.0}))

    def energy(x, v):
        return 0.5 * v * v + 0.5 * x * x + 0.25 * x ** 4

    e0 = energy(1.0, 0.0)
    drifts = []
    for N in (32, 64):
        r = rk.simulate(p, {"transient_periods": 0, "periods": 50, "samples": 1, "max_step": 10.0,
                            "min_steps_per_period": N, "accuracy": 2.5, "check": "none"}, tangents=0)
        assert int(r["refinement"]) == 1  # the fixed step itself is under test
        drifts.append(abs(energy(r["x"][-1], r["v"][-1]) - e0))
    # RK4's energy error is at least fourth order in h (for oscillatory orbits it is often
    # fifth: |R(i*w*h)| = 1 - (w*h)^6/144 per step for the linear part).
    order = np.log2(drifts[0] / drifts[1])
    assert 3.8 <= order <= 5.3


def test_stroboscopic_samples_match_an_independent_integrator():
    p = _full(F=0.5, x0=0.3, v0=-0.2)
    r = rk.simulate(p, {"transient_periods": 0, "periods": 10, "samples": 10, "check": "none", "duration": "fixed"},
                    tangents=0)
    T = 2 * np.pi / p["Omega"]
    ref = solve_ivp(_rhs(p), (0, 10 * T), [p["x0"], p["v0"]], method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=T * np.arange(1, 11))
    np.testing.assert_allclose(r["x"], ref.y[0], atol=1e-6)
    np.testing.assert_allclose(r["v"], ref.y[1], atol=1e-6)
