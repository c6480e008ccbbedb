"""Lyapunov exponents against Floquet theory computed independently (scipy) in the test."""

import numpy as np
from scipy.integrate import solve_ivp

import rayduff_kernels as rk

FIG1 = {"eps": 1.0, "alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.5, "lambda": 1.0, "Omega": 1.0,
        "gamma": 1.0, "F": 0.2226}


def _variational(p):
    eps, mu, beta, k1, k2 = p["eps"], p["mu"], p["beta"], p["k1"], p["k2"]
    gamma, alpha, lam, F, W = p["gamma"], p["alpha"], p["lambda"], p["F"], p["Omega"]

    def f(t, y):
        x, v = y[0], y[1]
        c = np.cos(W * t)
        a = F * c - (eps * mu * (1 - v * v) * v + eps * beta * v * v + eps * k1 * v * x + eps * k2 * v * v * x
                     + (gamma + alpha * c) * x + lam * x ** 3)
        ax = -(eps * k1 * v + eps * k2 * v * v + gamma + alpha * c + 3 * lam * x * x)
        av = -(eps * mu * (1 - 3 * v * v) + 2 * eps * beta * v + eps * k1 * x + 2 * eps * k2 * v * x)
        M = y[2:].reshape(2, 2)
        J = np.array([[0.0, 1.0], [ax, av]])
        return np.concatenate([[v, a], (J @ M).ravel()])
    return f


def _period_map(p, z):
    T = 2 * np.pi / p["Omega"]
    s = solve_ivp(_variational(p), (0, T), np.concatenate([z, np.eye(2).ravel()]), method="DOP853",
                  rtol=1e-12, atol=1e-13)
    return s.y[:2, -1], s.y[2:, -1].reshape(2, 2)


def _floquet_exponents(p, z0):
    T = 2 * np.pi / p["Omega"]
    f = _variational(p)
    z = solve_ivp(lambda t, y: f(t, np.concatenate([y, np.eye(2).ravel()]))[:2], (0, 200 * T), z0,
                  method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
    for _ in range(8):  # Newton on P(z) - z = 0: the locked (period-1) orbit
        Pz, M = _period_map(p, z)
        z = z - np.linalg.solve(M - np.eye(2), Pz - z)
    Pz, M = _period_map(p, z)
    assert np.linalg.norm(Pz - z) < 1e-10
    return np.sort(np.log(np.abs(np.linalg.eigvals(M))) / T)[::-1]


def test_locked_periodic_orbit_exponents_equal_floquet_exponents():
    p = dict(FIG1, x0=0.0, v0=0.0)
    floquet = _floquet_exponents(p, np.array([0.0, 0.0]))
    r = rk.simulate(p, {"transient_periods": 300, "periods": 2000, "samples": 20, "check": "none"})
    assert r["regime"] == rk.Regime.PERIODIC and r["period"] == 1
    assert abs((r["lle"] + r["lle2"]) / 2 - floquet.mean()) < 1e-5
    assert abs(r["lle"] - floquet[0]) < 5e-4


def test_sum_of_exponents_equals_mean_divergence_on_a_chaotic_orbit():
    # Fig. 1 parameters in the double well (gamma = -1): bounded chaos near F = 0.47.
    p = dict(FIG1, gamma=-1.0, F=np.array([0.47, 0.475]), x0=1.0, v0=0.0)
    r = rk.simulate(p, {"transient_periods": 100, "periods": 400, "samples": 10, "check": "none"})
    chaotic = r["regime"] == rk.Regime.CHAOTIC
    assert chaotic.any()
    assert np.all(r["lle"][chaotic] > 0.01)
    np.testing.assert_allclose((r["lle"] + r["lle2"])[chaotic], r["div_mean"][chaotic], atol=1e-4)


def test_stderr_is_reported_and_small_for_a_periodic_orbit():
    p = dict(FIG1, x0=0.0, v0=0.0)
    r = rk.simulate(p, {"transient_periods": 300, "periods": 500, "samples": 10, "check": "none"})
    assert 0 <= r["lle_stderr"] < 1e-3


def test_state_is_the_same_bit_for_bit_whatever_tangent_vectors_run_beside_it():
    # The tangent vectors never feed back into the state, so a Lyapunov map and a bifurcation
    # diagram of the same points must integrate the same trajectories. The model's defaults
    # (the paper's Fig. 7 set) over F in [0, 3] hold chaotic points, which amplify a last-bit
    # difference to a visible one within these periods; Fig. 15's points take the accuracy
    # control's recomputation and escape paths.
    fig15 = {"eps": 1.0, "mu": 1e-4, "beta": 0.5, "k1": 0.5, "k2": 0.5, "gamma": 1.0, "alpha": 0.3,
             "lambda": 1.0, "Omega": 3.0, "F": 10.0}
    rng = np.random.default_rng(3)
    cases = [
        ({"F": np.linspace(0.0, 3.0, 100), "x0": 1.0, "v0": 1.0}, {}),
        (dict(FIG1, gamma=-1.0, F=np.linspace(0.44, 0.5, 70), x0=1.0, v0=0.0), {}),
        (dict(fig15, x0=rng.uniform(-3, 3, 70), v0=rng.uniform(-3, 3, 70)), {"step_control": "step"}),
    ]
    for params, extra in cases:
        opts = dict({"duration": "fixed", "transient_periods": 60, "periods": 40, "samples": 8, "check": "none"},
                    **extra)
        runs = [rk.simulate(params, opts, tangents=t) for t in (0, 1, 2)]
        for r in runs[1:]:
            for key in ("x", "v", "tail", "escape_time", "refinement"):
                np.testing.assert_array_equal(r[key], runs[0][key], err_msg=key)
