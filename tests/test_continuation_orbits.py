"""Continuation of periodic orbits: the derivatives, the multipliers, the small-forcing
limit, the seeds, a round trip through two folds, and bad input.

References computed inside the tests: the model's equation written out again here (not
rayduff_kernels.rhs), scipy's DOP853 on the state and variational equations, central
differences of single.advance, the closed-form linear response, brute-force simulation.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rayduff_kernels as rk
from rayduff_kernels.continuation import (
    ContinuationOptions, continue_orbit, seed_from_harmonic_balance, seed_from_samples, seed_from_state,
)
from rayduff_kernels.model import resolve_fields
from rayduff_kernels.rhs import ROW, coefficient_rows
from rayduff_kernels.single import N_DIRECTION, advance, period_map, period_map_tangents, period_samples

FIG1 = dict(alpha=0.0, beta=0.5, k1=0.5, k2=0.5, mu=0.5, eps=1.0, Omega=1.0, **{"lambda": 1.0})


def accel(x, v, t, P):
    """x'' of the model (issue/paper Eq. 1), spelled out independently of rhs.py."""
    eps, W = P["eps"], P["Omega"]
    return (P["F"] * math.cos(W * t) - eps * P["mu"] * (1 - v * v) * v - eps * P["beta"] * v * v
            - eps * P["k1"] * v * x - eps * P["k2"] * v * v * x - (P["gamma"] + P["alpha"] * math.cos(W * t)) * x
            - P["lambda"] * x ** 3)


def jac(x, v, t, P):
    eps, W = P["eps"], P["Omega"]
    ax = -(P["gamma"] + P["alpha"] * math.cos(W * t)) - 3 * P["lambda"] * x * x - eps * P["k1"] * v - eps * P["k2"] * v * v
    av = -eps * P["mu"] * (1 - 3 * v * v) - 2 * eps * P["beta"] * v - eps * P["k1"] * x - 2 * eps * P["k2"] * v * x
    return ax, av


def scipy_monodromy(P, x, v, periods=1):
    """State after `periods` periods and the monodromy matrix, by DOP853 on the variational equations."""
    def f(t, y):
        ax, av = jac(y[0], y[1], t, P)
        return [y[1], accel(y[0], y[1], t, P), y[3], ax * y[2] + av * y[3], y[5], ax * y[4] + av * y[5]]

    T = 2 * math.pi / P["Omega"] * periods
    sol = solve_ivp(f, (0, T), [x, v, 1, 0, 0, 1], method="DOP853", rtol=1e-12, atol=1e-13)
    y = sol.y[:, -1]
    return y[:2], np.array([[y[2], y[4]], [y[3], y[5]]])


def full(P):
    return {**{p.name: p.default for p in rk.PARAMETERS}, **P}


@pytest.mark.timeout(60)
def test_parameter_derivatives_against_central_differences():
    """Every parameter direction of period_map_tangents against central differences of
    single.advance (the plain map), and its monodromy columns against single.period_map."""
    P = full(dict(FIG1, gamma=-1.0, alpha=0.2, F=0.4, Omega=1.1))
    names = [p.name for p in rk.PARAMETERS]
    n, x0, v0 = 200, 0.7, -0.2

    def coeffs(Q):
        _, t = resolve_fields(Q)
        return np.ascontiguousarray(coefficient_rows(t)[:, 0]), float(t[ROW["Omega"], 0])

    c, W = coeffs(P)
    dirs = np.zeros((len(names), N_DIRECTION))
    for j, name in enumerate(names):
        h = 1e-6
        cp, Wp = coeffs({**P, name: P[name] + h})
        cm, Wm = coeffs({**P, name: P[name] - h})
        dirs[j, :8] = (cp - cm) / (2 * h)
        dirs[j, 8] = (Wp - Wm) / (2 * h)
    x1, v1, tan, strobe, xmin, xmax, escaped = period_map_tangents(x0, v0, c, W, n, 2, 1e5, dirs)
    assert not escaped and strobe.shape == (2, 2) and xmin <= min(x0, x1) and xmax >= max(x0, x1)
    xa, va, Ma, _ = period_map(x0, v0, c, W, n, 1e5)
    xb, vb, Mb, _ = period_map(xa, va, c, W, n, 1e5)
    assert np.array_equal(strobe[1], [xa, va]) and (x1, v1) == (xb, vb)
    np.testing.assert_allclose(tan[:, :2], Mb @ Ma, rtol=1e-12, atol=1e-12)
    for j, name in enumerate(names):
        h = 1e-5 * max(1.0, abs(P[name]))
        cp, Wp = coeffs({**P, name: P[name] + h})
        cm, Wm = coeffs({**P, name: P[name] - h})
        fd = (np.array(advance(x0, v0, cp, Wp, n, 2, 1e5)[:2]) - np.array(advance(x0, v0, cm, Wm, n, 2, 1e5)[:2])) / (2 * h)
        np.testing.assert_allclose(tan[:, 2 + j], fd, rtol=1e-6, atol=1e-8, err_msg=name)


@pytest.mark.timeout(120)
def test_multipliers_against_scipy_monodromy():
    """Orbits and Floquet multipliers along a branch (a complex pair, real ones, period 1 and
    2) against DOP853 (rtol 1e-12) on the variational equations from the same state: the RK4
    orbit closes under DOP853 to 1e-7 and the multipliers agree to 1e-6 (RK4 at 315 steps per
    period is accurate to ~1e-9 here)."""
    seed = seed_from_state({**FIG1, "gamma": 1.0, "F": 0.0}, 0.0, 0.0)
    br = continue_orbit(seed, "F", (0.0, 1.0), values=[0.2, 0.6])
    pts = list(br.values_found)
    assert [round(p.value, 12) for p in pts] == [0.2, 0.6]
    seed2 = seed_from_state({**FIG1, "gamma": -1.0, "F": 0.0}, 1.0, 0.0)
    br2 = continue_orbit(seed2, "F", (0.0, 0.5), values=[0.3, 0.48])
    pts += list(br2.values_found)
    kinds = []
    for p in pts:
        end, M = scipy_monodromy(full(p.params), p.x, p.v)
        assert np.max(np.abs(end - [p.x, p.v])) < 1e-7
        mu = np.sort_complex(np.linalg.eigvals(M))
        np.testing.assert_allclose(np.sort_complex(p.multipliers), mu, atol=1e-6)
        kinds.append("complex" if abs(mu[0].imag) > 1e-3 else "real")
    assert "complex" in kinds and "real" in kinds
    # the period-2 orbit after the period doubling at F ~ 0.454 (gamma = -1)
    pd = next(b for b in br2.bifurcations if b.kind == "period_doubling")
    two = rk.switch_period_doubling(pd)
    br3 = continue_orbit(two, "F", (0.0, 0.46), values=[0.458])
    (p,) = br3.values_found
    assert p.period == 2 and p.strobe.shape == (2, 2)
    end, M = scipy_monodromy(full(p.params), p.x, p.v, periods=2)
    assert np.max(np.abs(end - [p.x, p.v])) < 1e-7
    mid, _ = scipy_monodromy(full(p.params), p.x, p.v, periods=1)
    np.testing.assert_allclose(mid, p.strobe[1], atol=1e-7)
    assert np.max(np.abs(mid - [p.x, p.v])) > 1e-2  # a true period-2 orbit
    np.testing.assert_allclose(np.sort_complex(p.multipliers), np.sort_complex(np.linalg.eigvals(M)), atol=1e-6)


@pytest.mark.timeout(60)
def test_small_forcing_limit_is_the_linear_response():
    """gamma = +1, Fig. 1 damping, Omega = 1.3: the branch from the equilibrium at F = 0.

    Closed forms (weakly nonlinear expansion, x = F*G*cos(Omega*t - phi) + O(F^2)):
    the first harmonic's amplitude is F*G, G = 1/sqrt((gamma - Omega^2)^2 + (eps*mu*Omega)^2),
    with a relative correction O(F^2) (the quadratic terms feed only the mean and the second
    harmonic at O(F^2)); the mean of x is -eps*beta*<v^2>/gamma = -eps*beta*(F*G*Omega)^2/(2*gamma)
    + O(F^3). Measured here: relative error of the first harmonic 1.4e-8, 1.5e-6, 1.5e-4 at
    F = 1e-4, 1e-3, 1e-2 (1.5*F^2); mean/F^2 = -0.47018 against -0.47023.
    The branch's (max - min)/2 samples x at the RK4 steps, so it may read low by up to
    (1 - cos(pi/n)) ~ 5e-5 relative."""
    P = {**FIG1, "gamma": 1.0, "Omega": 1.3}
    W, n_values = 1.3, [1e-4, 1e-3, 1e-2]
    seed = seed_from_state({**P, "F": 0.0}, 0.0, 0.0)
    br = continue_orbit(seed, "F", (0.0, 0.02), values=n_values, options={"ds": 1e-3, "ds_max": 1e-3})
    G = 1.0 / math.sqrt((1.0 - W ** 2) ** 2 + (0.5 * W) ** 2)
    mean_coef = -0.5 * G ** 2 * W ** 2 / (2 * 1.0)
    rel, means = [], []
    for p in br.values_found:
        _, t = resolve_fields(p.params)
        xs, _ = period_samples(p.x, p.v, np.ascontiguousarray(coefficient_rows(t)[:, 0]), W, br.steps_per_period, 1e5)
        th = 2 * np.pi * np.arange(xs.size) / xs.size
        rel.append(abs(2 * abs(np.mean(xs * np.exp(-1j * th))) / (p.value * G) - 1))
        means.append(np.mean(xs) / p.value ** 2)
    F = np.array(n_values)
    assert np.all(np.array(rel) < 2 * F ** 2 + 1e-7)
    assert 0.5 < (rel[2] / F[2] ** 2) / (rel[1] / F[1] ** 2) < 2  # the error is O(F^2)
    assert abs(means[1] / mean_coef - 1) < 1e-3
    assert np.all(br.stable)
    small = (br.values > 0) & (br.values <= 1e-2)
    assert small.sum() >= 3
    A = br.amplitude[small] / (br.values[small] * G)
    assert np.all(np.abs(A - 1) < 1e-4 + 2 * br.values[small] ** 2)


def _amplitude(br, p):
    """(max - min)/2 of x over one period through the located point, by single.advance_extrema."""
    from rayduff_kernels.single import advance_extrema

    _, t = resolve_fields(p.params)
    c = np.ascontiguousarray(coefficient_rows(t)[:, 0])
    _, _, lo, hi, _ = advance_extrema(p.x, p.v, c, p.params["Omega"], br.steps_per_period, 0, 1, 1e5)
    return 0.5 * (hi - lo)


@pytest.mark.timeout(120)
def test_seeds_from_harmonic_balance_state_and_samples_agree_with_simulation():
    """Three seeds of the same stable orbit (gamma = +1, F = 0.2226: the notes' simulation
    settles at A = 0.512) agree with each other and with DOP853's steady amplitude and
    offset, (max - min)/2 and (max + min)/2 of x (amplitude_sweep's definition)."""
    P = {**FIG1, "gamma": 1.0, "F": 0.2226}
    hb = seed_from_harmonic_balance(P, 0)
    st = seed_from_state(P, 0.3, 0.2)
    sim = rk.simulate({**P, "x0": 0.0, "v0": 0.0}, {"transient_periods": 400, "samples": 8, "periods": 8,
                                                    "check": "none"}, tangents=0)
    assert int(sim["period"]) == 1
    smp = seed_from_samples(P, sim["x"], sim["v"], 1)
    for s in (st, smp):
        assert abs(s.x - hb.x) < 1e-9 and abs(s.v - hb.v) < 1e-9
    assert hb.stable and hb.source == "harmonic_balance"
    br = continue_orbit(hb, "F", (0.2, 0.25), values=[0.2226])
    (p,) = br.values_found
    # DOP853 from (0, 0), 200 periods, then x over the last 20 at 200 points per period
    c = full(P)
    T = 2 * math.pi
    sol = solve_ivp(lambda t, y: [y[1], accel(y[0], y[1], t, c)], (0, 200 * T), [0.0, 0.0], method="DOP853",
                    rtol=1e-10, atol=1e-12, t_eval=np.linspace(180 * T, 200 * T, 4001))
    A_sim, off_sim = 0.5 * np.ptp(sol.y[0]), 0.5 * (sol.y[0].max() + sol.y[0].min())
    i = int(np.argmin(np.abs(br.values - 0.2226)))
    assert abs(br.values[i] - 0.2226) < 0.01
    assert abs(_amplitude(br, p) - A_sim) < 2e-4 and abs(A_sim - 0.512) < 2e-3
    assert abs(br.amplitude[i] - A_sim) < 0.05 * A_sim  # the nearest branch point, within a step
    sweep = rk.amplitude_sweep({**{k: val for k, val in P.items() if k != "F"}, "x0": 0.0, "v0": 0.0}, "F", [0.2226])
    assert abs(sweep["up_xi"][0] - off_sim) < 2e-3
    _, t = resolve_fields(p.params)
    from rayduff_kernels.single import advance_extrema

    _, _, lo, hi, _ = advance_extrema(p.x, p.v, np.ascontiguousarray(coefficient_rows(t)[:, 0]), 1.0,
                                      br.steps_per_period, 0, 1, 1e5)
    assert abs(0.5 * (hi + lo) - off_sim) < 2e-4


@pytest.mark.timeout(120)
def test_through_two_folds_and_back_returns_to_the_starting_orbit():
    """gamma = +1, Fig. 1 damping, F = 0.3, continued in Omega (its derivative runs through
    the step h): the resonance curve folds at Omega ~ 1.417 and back at ~ 1.285. From
    Omega = 1.2 on the upper branch through both folds to Omega = 1.5, then from there back
    through both: the run ends on the starting orbit, and both runs find the same folds.
    Every point is checked against a fresh Newton solve at its Omega (monodromy only)."""
    P = {**FIG1, "gamma": 1.0, "F": 0.3}
    opts = ContinuationOptions(steps_per_period=630)
    start = continue_orbit(seed_from_state({**P, "Omega": 0.5}, 0.0, 0.0, options=opts), "Omega", (0.5, 1.2),
                           options=opts)
    seed = seed_from_state({**P, "Omega": 1.2}, start.x[-1], start.v[-1], options=opts)
    assert start.values[-1] == 1.2 and start.stop_reason == "bound"
    fwd = continue_orbit(seed, "Omega", (1.2, 1.5), options=opts)
    folds = [b.value for b in fwd.bifurcations if b.kind == "fold"]
    assert len(folds) == 2 and folds[0] > folds[1] and fwd.stop_reason == "bound"
    assert np.any(np.diff(fwd.values) < 0)  # it did come back in Omega
    back_seed = seed_from_state({**P, "Omega": 1.5}, fwd.x[-1], fwd.v[-1], options=opts)
    back = continue_orbit(back_seed, "Omega", (1.2, 1.5), direction=-1, options=opts)
    folds_back = [b.value for b in back.bifurcations if b.kind == "fold"]
    np.testing.assert_allclose(sorted(folds_back), sorted(folds), atol=1e-9)
    assert back.values[-1] == 1.2
    assert abs(back.x[-1] - seed.x) < 1e-9 and abs(back.v[-1] - seed.v) < 1e-9
    # independent: Newton at fixed Omega (period_map's monodromy, no parameter derivative)
    for i in range(0, len(fwd), 7):
        q = seed_from_state({**P, "Omega": float(fwd.values[i])}, fwd.x[i], fwd.v[i], options=opts)
        assert abs(q.x - fwd.x[i]) < 1e-8 and abs(q.v - fwd.v[i]) < 1e-8
    assert np.all(fwd.resolved == 1)


def _fold():
    seed = seed_from_state({**FIG1, "gamma": -1.0, "F": 0.0}, 1.0, 0.0)
    return continue_orbit(seed, "F", (0.0, 2.0), stop_at=("fold",)).bifurcations[-1]


@pytest.mark.parametrize("call, field", [
    (lambda s: continue_orbit(s, "x0", (0, 1)), "parameter"),
    (lambda s: continue_orbit(s, "nope", (0, 1)), "parameter"),
    (lambda s: continue_orbit(s, "F", (1, 0)), "bounds"),
    (lambda s: continue_orbit(s, "F", (0.5, 1.0)), "bounds"),
    (lambda s: continue_orbit(s, "Omega", (0.0, 2.0)), "bounds"),
    (lambda s: continue_orbit(s, "F", (0, 1), direction=0), "direction"),
    (lambda s: continue_orbit(s, "F", (0, 1), stop_at=["cusp"]), "stop_at"),
    (lambda s: continue_orbit(s, "F", (0, 1), values=[float("nan")]), "values"),
    (lambda s: continue_orbit(s, "F", (0, 1), options={"ds_max": -1}), "ds_max"),
    (lambda s: continue_orbit(s, "F", (0, 1), options={"speed": 2}), "speed"),
    (lambda s: continue_orbit("seed", "F", (0, 1)), "seed"),
    (lambda s: seed_from_state({**FIG1, "F": 0.1}, 0.0, float("inf")), "v"),
    (lambda s: seed_from_state({**FIG1, "F": 0.1}, 0.0, 0.0, period=0), "period"),
    (lambda s: seed_from_state({**FIG1, "x0": 0.1}, 0.0, 0.0), "x0"),
    (lambda s: seed_from_state({**FIG1, "Omega": -1}, 0.0, 0.0), "Omega"),
    (lambda s: seed_from_state({**FIG1, "gamma": [1, 2]}, 0.0, 0.0), "gamma"),
    (lambda s: seed_from_samples(FIG1, [0.1, 0.2, 0.1, 0.2, 0.1], [0.0] * 5, 1), "period"),
    (lambda s: seed_from_samples(FIG1, [0.1, 0.2], [0.0, 0.0], 1), "x_samples"),
    (lambda s: seed_from_harmonic_balance({**FIG1, "F": 0.1}, 7), "solution"),
    (lambda s: rk.switch_period_doubling(s), "point"),
    (lambda s: rk.follow_period_doublings(s, "F", (0, 1), 0), "doublings"),
    (lambda s: rk.continue_bifurcation(s, "Omega", (0.5, 1.5)), "point"),
    (lambda s: rk.continue_bifurcation(_fold(), "F", (0.5, 1.5)), "parameter"),
    (lambda s: rk.continue_bifurcation(_fold(), "Omega", (1.5, 2.5)), "bounds"),
    (lambda s: rk.continue_bifurcation(_fold(), "Omega", (0.5, 1.5), first_bounds=(0, 0.5)), "first_bounds"),
    (lambda s: rk.continue_bifurcation(_fold(), "Omega", (0.5, 1.5), values="abc"), "values"),
])
@pytest.mark.timeout(60)
def test_bad_input_names_the_field(call, field):
    seed = seed_from_state({**FIG1, "gamma": 1.0, "F": 0.0}, 0.0, 0.0)
    with pytest.raises(ValueError, match=rf"^'{field}'"):
        call(seed)
