"""Adaptive duration and exponent-consistent labels, at default settings, against independent methods.

References are computed here: scipy's DOP853 (escape times, strobe points, a two-trajectory
Benettin exponent), Newton shooting on the period map with its monodromy matrix (a period-1
orbit and its Floquet exponents), and analytic values (a torus has lle = 0).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rayduff_kernels as rk
from scipy_model import rhs, variational

#: The paper's Fig. 7 set, from rest (the README quickstart before issue 20).
FIG7 = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
        "Omega": 1.0, "x0": 0.0, "v0": 0.0}
#: Fig. 9 set with F = 10, Omega = 3: the Fig. 15 basin's parameters.
FIG15 = {"eps": 1.0, "mu": 1e-4, "beta": 0.5, "k1": 0.5, "k2": 0.5, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
         "Omega": 3.0, "F": 10.0}


def period_map(p, z, periods=1, rtol=1e-12):
    T = 2 * math.pi / p["Omega"]
    s = solve_ivp(variational(p), (0, periods * T), np.concatenate([z, np.eye(2).ravel()]), method="DOP853",
                  rtol=rtol, atol=1e-13)
    return s.y[:2, -1], s.y[2:, -1].reshape(2, 2)


def strobe(p, z, periods, rtol=1e-11):
    T = 2 * math.pi / p["Omega"]
    s = solve_ivp(rhs(p), (0, periods * T), z, method="DOP853", rtol=rtol, atol=1e-12,
                  t_eval=T * np.arange(1, periods + 1))
    return s.y.T


@pytest.mark.timeout(300)
def test_the_quickstarts_slow_escapes_are_labelled_escaped_at_dop853s_escape_times():
    """Issue 15: F = 0.05-0.15 from rest were labelled quasi-periodic by 200 + 200 fixed periods;
    they escape after 444-727 periods (the issue's DOP853: t = 4567, 3402, 2790)."""
    F = np.array([0.05, 0.1, 0.15])
    r = rk.simulate(dict(FIG7, F=F))
    assert np.all(r["regime"] == rk.Regime.ESCAPED)
    for i, f in enumerate(F):
        p = dict(FIG7, F=f)
        event = lambda t, y: max(abs(y[0]), abs(y[1])) - 1e5  # noqa: E731  (the default escape radius)
        event.terminal = True
        ref = solve_ivp(rhs(p), (0, 6000.0), [0.0, 0.0], method="DOP853", rtol=1e-11, atol=1e-12, events=event)
        assert ref.status == 1
        t_ref = ref.t_events[0][0]
        assert abs(r["escape_time"][i] - t_ref) < 0.01 * t_ref, (f, r["escape_time"][i], t_ref)
    np.testing.assert_allclose(r["escape_time"], [4567, 3402, 2790], atol=1.0)


@pytest.mark.timeout(300)
def test_the_quickstarts_slowly_converging_orbits_are_periodic_with_their_floquet_exponents():
    """F = 2.7-2.85 from rest converge to a period-1 orbit at 0.99 per period (issue 15): labelled
    periodic, period 1, the cycle point where Newton shooting on DOP853's period map puts the
    fixed point, and lle, lle2 the Floquet exponents of its monodromy matrix."""
    F = np.array([2.7, 2.75, 2.8, 2.85])
    r = rk.simulate(dict(FIG7, F=F))
    assert np.all(r["regime"] == rk.Regime.PERIODIC) and np.all(r["period"] == 1)
    T = 2 * math.pi
    for i, f in enumerate(F):
        p = dict(FIG7, F=f)
        z = r["tail"][i, -1].copy()
        for _ in range(6):
            Pz, M = period_map(p, z)
            z = z - np.linalg.solve(M - np.eye(2), Pz - z)
        Pz, M = period_map(p, z)
        assert np.linalg.norm(Pz - z) < 1e-9
        mu = np.linalg.eigvals(M)
        assert np.all(np.abs(mu) < 1)  # an attracting cycle
        floquet = np.sort(np.log(np.abs(mu)) / T)[::-1]
        size = 1 + np.abs(r["tail"][i, -1]).max()
        assert np.abs(r["tail"][i, -1] - z).max() < ScanDefaults.periodic_tol * size
        assert abs(r["lle"][i] - floquet[0]) < 1e-5 and abs(r["lle2"][i] - floquet[1]) < 1e-5
        assert r["lle"][i] + 3 * r["lle_stderr"][i] < 0


class ScanDefaults:
    periodic_tol = rk.ScanOptions().periodic_tol


@pytest.mark.timeout(120)
def test_a_forced_self_excited_rayleigh_torus_is_quasiperiodic_with_lle_zero_within_its_error():
    """mu < 0: a self-excited limit cycle (frequency ~1), forced weakly at the golden mean 1.618,
    far from locking: an invariant curve of the period map (lle = 0, lle2 < 0)."""
    p = {"eps": 1.0, "mu": -0.1, "beta": 0.0, "k1": 0.0, "k2": 0.0, "gamma": 1.0, "alpha": 0.0, "lambda": 0.0,
         "F": 0.05, "Omega": 1.618, "x0": 1.0, "v0": 0.0}
    r = rk.simulate(p)
    assert r["regime"] == rk.Regime.QUASIPERIODIC
    assert abs(r["lle"]) <= r["lle_stderr"] and r["lle2"] < 0
    assert abs(r["lle2"] - (-0.1)) < 0.01  # the limit cycle's own contraction, ~eps*mu
    # DOP853: its strobe points do not repeat (p <= max_period, 10 x the periodic tolerance)
    # and lie on one closed curve with ours
    ref = strobe(p, [1.0, 0.0], 600)[300:]
    for q in range(1, rk.ScanOptions().max_period + 1):
        assert np.abs(ref[q:] - ref[:-q]).max() > 1e-3 * (1 + np.abs(ref).max())
    ours = r["tail"][~np.isnan(r["tail"][:, 0])]
    d = np.abs(ours[:, None, :] - ref[None, :, :]).max(axis=-1).min(axis=1)
    assert d.max() < 0.05 * np.abs(ref).max()


@pytest.mark.timeout(120)
def test_a_period_four_orbit_is_labelled_period_four():
    """Fig. 15's regular attractor: DOP853 from our last strobe point returns after exactly 4
    periods (and not after 1 or 2), its multipliers inside the unit circle.

    The start is the attractor's strobe point as DOP853 (rtol 1e-12) reaches it from rest after
    400 periods, rounded: from rest itself every integrator loses the true orbit within ~25
    periods of a chaotic transient that lasts 150-430, so whether a run ends on this attractor
    or escapes there is decided by rounding, not by accuracy (issue 17: the per-step control,
    as accurate as the period control, escapes from rest at t = 316)."""
    r = rk.simulate(dict(FIG15, x0=1.6477, v0=-2.4116))
    assert r["regime"] == rk.Regime.PERIODIC and r["period"] == 4
    z = r["tail"][-1].copy()
    size = 1 + np.abs(z).max()
    # Newton on DOP853's fourth iterate of the period map, from our point: the true cycle
    ours = z.copy()
    for _ in range(6):
        Pz, M = period_map(FIG15, z, periods=4)
        z = z - np.linalg.solve(M - np.eye(2), Pz - z)
    Pz, M = period_map(FIG15, z, periods=4)
    assert np.abs(Pz - z).max() < 1e-9 * size
    # ours lies on it within the integration error of RK4 at the default step (the check tolerance)
    assert np.abs(ours - z).max() < rk.ScanOptions().check_sample_tol * size
    pts = strobe(FIG15, z, 2, rtol=1e-12)
    assert np.abs(pts[0] - z).max() > 0.1 and np.abs(pts[1] - z).max() > 0.1  # not period 1 or 2
    mu = np.abs(np.linalg.eigvals(M))
    assert np.all(mu < 1)
    assert abs(r["lle"] - math.log(mu.max()) / (4 * 2 * math.pi / 3)) < 1e-4


@pytest.mark.timeout(120)
def test_a_slow_focus_near_a_quarter_rotation_is_period_one():
    """README example point F = 0.0508, Omega = 1.338: a period-1 orbit whose multipliers are a
    complex pair of modulus 0.9987 turning 0.257 per period, so its strobe points nearly repeat
    after 4 periods long before they converge (a 5000-period fixed window calls it period 4).
    Newton shooting on DOP853's period map finds the fixed point our cycle sits on."""
    p = dict(FIG7, F=0.05084745762711865, Omega=1.3379310344827586)
    r = rk.simulate(p)
    assert r["regime"] == rk.Regime.PERIODIC and r["period"] == 1
    z = r["cycle"][0].copy()
    for _ in range(6):
        Pz, M = period_map(p, z)
        z = z - np.linalg.solve(M - np.eye(2), Pz - z)
    Pz, M = period_map(p, z)
    mu = np.linalg.eigvals(M)
    assert np.abs(Pz - z).max() < 1e-12 and np.all(np.abs(mu) < 1)
    assert abs(abs(np.angle(mu[0])) / (2 * math.pi) - 0.25) < 0.01  # the near-quarter rotation
    assert np.abs(r["cycle"][0] - z).max() < 1e-6


@pytest.mark.timeout(240)
def test_a_chaotic_orbit_is_chaotic_and_its_lle_agrees_with_a_two_trajectory_estimate():
    """Fig. 1's parameters in the double well (gamma = -1), F = 0.47: bounded chaos. The
    reference is Benettin's two-trajectory method with DOP853: a twin 1e-8 away, the
    separation renormalised every period, its log growth averaged over 600 periods (standard
    error from 20 block means)."""
    p = {"eps": 1.0, "alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.5, "lambda": 1.0, "Omega": 1.0,
         "gamma": -1.0, "F": 0.47, "x0": 1.0, "v0": 0.0}
    r = rk.simulate(p)
    assert r["regime"] == rk.Regime.CHAOTIC
    assert r["lle"] > rk.ScanOptions().chaos_threshold and r["lle"] > 3 * r["lle_stderr"]
    f = rhs(p)
    T = 2 * math.pi
    a = np.array(r["tail"][-1])  # on the attractor
    d0 = 1e-8
    b = a + np.array([d0, 0.0])
    logs = []
    for k in range(600):
        ya = solve_ivp(f, (k * T, (k + 1) * T), a, method="DOP853", rtol=1e-10, atol=1e-12).y[:, -1]
        yb = solve_ivp(f, (k * T, (k + 1) * T), b, method="DOP853", rtol=1e-10, atol=1e-12).y[:, -1]
        d = np.linalg.norm(yb - ya)
        logs.append(math.log(d / d0))
        a, b = ya, ya + (yb - ya) * (d0 / d)
    blocks = np.asarray(logs).reshape(20, -1).sum(axis=1) / (30 * T)
    lle_b, se_b = blocks.mean(), blocks.std(ddof=1) / math.sqrt(20)
    assert abs(r["lle"] - lle_b) < 3 * math.hypot(r["lle_stderr"], se_b), (r["lle"], r["lle_stderr"], lle_b, se_b)


@pytest.mark.timeout(60)
def test_labels_follow_the_exponents_rules():
    """The label table: every settled bounded case gets exactly one label, a significantly
    negative lle without a recurrence is never a torus, a repelling cycle is no attractor."""
    O, R = rk.Outcome, rk.Regime
    outcome = np.array([O.APERIODIC] * 6 + [O.PERIODIC, O.ESCAPED, O.UNSETTLED, O.PERIODIC])
    lle = np.array([0.05, 0.005, 0.0001, -0.005, 0.0, 0.05, -0.1, np.nan, 0.0, 0.025])
    se = np.array([0.001, 0.001, 0.001, 0.001, 0.001, 0.02, 1e-9, np.nan, 0.001, 1e-8])
    lle2 = np.array([-1, -1, -1, -1, 0.001, -1, -0.2, np.nan, -1.0, -0.2])
    got = rk.classify.label(outcome, lle, se, lle2, chaos_threshold=0.01, tangents=2)
    want = [R.CHAOTIC, R.WEAKLY_CHAOTIC, R.QUASIPERIODIC, R.UNSETTLED, R.UNSETTLED, R.QUASIPERIODIC,
            R.PERIODIC, R.ESCAPED, R.UNSETTLED, R.UNSETTLED]
    np.testing.assert_array_equal(got, want)


@pytest.mark.timeout(120)
def test_an_orbit_unsettled_at_the_budget_is_unsettled_not_quasiperiodic():
    """F = 2.7 needs ~1200 periods to settle (previous test); with a budget of 300 it must say
    so: unsettled (never quasi-periodic), with its exponents still averaged over the window."""
    r = rk.simulate(dict(FIG7, F=2.7), {"max_transient_periods": 300})
    assert r["regime"] == rk.Regime.UNSETTLED and r["outcome"] == rk.Outcome.UNSETTLED
    assert r["window_periods"] == rk.ScanOptions().periods and r["periods_run"] >= 300
    assert np.isfinite(r["lle"]) and np.isfinite(r["lle_stderr"])


@pytest.mark.timeout(120)
def test_fixed_windows_remain_reachable_and_run_exactly_their_periods():
    """duration = fixed runs transient_periods + periods for every bounded trajectory (the
    behaviour the benchmark compares with); adaptive runs each as long as it needs."""
    F = np.array([1.0, 2.7, 3.0])
    fixed = rk.simulate(dict(FIG7, F=F), {"duration": "fixed", "transient_periods": 200, "periods": 200})
    bounded = ~np.isfinite(fixed["escape_time"])
    assert np.all(fixed["periods_run"][bounded] == 400) and np.all(fixed["window_periods"][bounded] == 200)
    adaptive = rk.simulate(dict(FIG7, F=F))
    assert len(set(adaptive["periods_run"].tolist())) > 1
