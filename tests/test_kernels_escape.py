"""Escape detection, lane independence and the half-step resolution check."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rayduff_kernels as rk
import scipy_model

QUADRATIC_BLOWUP = {"eps": 1.0, "mu": 0.0, "beta": 1.0, "k1": 0.0, "k2": 0.0, "gamma": 0.0, "alpha": 0.0,
                    "lambda": 0.0, "F": 0.0, "Omega": 1.0, "x0": 0.0}


def test_escape_is_labelled_with_its_time():
    # x'' = -beta*x'^2 with v0 = -1: v(t) = -1/(1 - t), so |v| reaches R at t = 1 - 1/R.
    for radius in (1e3, 1e5):
        r = rk.simulate(dict(QUADRATIC_BLOWUP, v0=-1.0), {"transient_periods": 0, "periods": 3, "samples": 2,
                                                          "escape_radius": radius, "check": "none"})
        assert r["regime"] == rk.Regime.ESCAPED
        assert abs(r["escape_time"] - (1 - 1 / radius)) < 1e-4
        assert np.isnan(r["lle"]) and np.all(np.isnan(r["x"]))


def test_bounded_orbits_get_the_same_values_alone_and_beside_escaping_ones():
    fig9 = {"alpha": 0.3, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 1e-4, "lambda": 1.0, "gamma": 1.0, "Omega": 3.0}
    F = np.array([5.0, 20.0, 10.0, 25.0, 15.0, 30.0])
    opts = {"transient_periods": 20, "periods": 40, "samples": 5, "check": "none"}
    batch = rk.simulate(dict(fig9, F=F), opts)
    escaped = batch["regime"] == rk.Regime.ESCAPED
    assert escaped.any() and (~escaped).any()
    for i in np.flatnonzero(~escaped):
        alone = rk.simulate(dict(fig9, F=F[i]), opts)
        for key in ("x", "v", "lle", "lle2", "div_mean", "lle_stderr", "regime", "escape_time"):
            np.testing.assert_array_equal(alone[key], batch[key][i], err_msg=key)


def test_large_batches_are_independent_of_neighbours():
    F = np.linspace(0.0, 3.0, 150)
    opts = {"transient_periods": 5, "periods": 20, "samples": 3, "check": "none"}
    batch = rk.simulate({"F": F}, opts, tangents=1)
    part = rk.simulate({"F": F[37:41]}, opts, tangents=1)
    np.testing.assert_array_equal(part["x"], batch["x"][37:41])
    np.testing.assert_array_equal(part["lle"], batch["lle"][37:41])


def test_resolution_check_flags_a_coarse_step_on_an_orbit_that_escapes():
    # Self-excited damping mu > 0 with no restoring nonlinearity: an orbit started just outside
    # the unstable cycle escapes (checked with scipy here); RK4's numerical damping at a
    # deliberately coarse step (6 steps per period) keeps it bounded instead.
    p = {"eps": 1.0, "mu": 0.1, "beta": 0.0, "k1": 0.0, "k2": 0.0, "gamma": 1.0, "alpha": 0.0, "lambda": 0.0,
         "F": 0.0, "Omega": 1.0, "x0": 0.0, "v0": 1.2}

    def rhs(t, y):
        return [y[1], -(0.1 * (1 - y[1] ** 2) * y[1] + y[0])]

    event = lambda t, y: abs(y[1]) - 1e5  # noqa: E731
    event.terminal = True
    truth = solve_ivp(rhs, (0, 60 * 2 * np.pi), [0.0, 1.2], method="DOP853", rtol=1e-11, atol=1e-12, events=event)
    assert truth.status == 1  # escapes
    coarse = {"transient_periods": 0, "periods": 60, "samples": 10, "max_step": 10.0, "min_steps_per_period": 6,
              "accuracy": 2.5, "check": "all"}
    r = rk.simulate(p, coarse, tangents=0)
    assert r["regime"] != rk.Regime.ESCAPED
    assert r["resolved"] == 0
    fine = rk.simulate(p, dict(coarse, min_steps_per_period=64, accuracy=0.5), tangents=0)
    assert fine["regime"] == rk.Regime.ESCAPED and fine["resolved"] == 1
    assert abs(fine["escape_time"] - truth.t[-1]) < 0.01 * truth.t[-1]


@pytest.mark.parametrize("control", ["step", "period"])
def test_excursions_that_return_are_followed_not_cut(control):
    # Fig. 9 parameters: orbits pass |v| = 1000 and come back before the final blow-up. The
    # accuracy control refines those steps (step_control step) or periods (period, the control
    # before issue 17); with either, the escape time agrees with scipy's.
    p = {"alpha": 0.3, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 1e-4, "lambda": 1.0, "gamma": 1.0, "Omega": 3.0,
         "F": 20.0, "x0": 1.0, "v0": 1.0, "eps": 1.0}

    rhs = scipy_model.rhs(p)

    event = lambda t, y: max(abs(y[0]), abs(y[1])) - 1e5  # noqa: E731
    event.terminal = True
    truth = solve_ivp(rhs, (0, 100 * 2 * np.pi / 3), [1.0, 1.0], method="DOP853", rtol=1e-11, atol=1e-11,
                      events=event, max_step=0.01)
    assert truth.status == 1
    r = rk.simulate(p, {"transient_periods": 0, "periods": 100, "samples": 2, "check": "all", "step_control": control},
                    tangents=0)
    assert r["regime"] == rk.Regime.ESCAPED
    assert int(r["refinement"]) > 8
    assert abs(r["escape_time"] - truth.t[-1]) < 0.02 * truth.t[-1]


@pytest.mark.parametrize("tangents", [0, 1, 2])
def test_an_easy_orbit_gets_the_same_values_beside_a_hard_one(tangents):
    # A set whose lanes all passed their last run by the rate bound alone takes the step loops
    # without the error estimate; one hard lane gives the whole set the loops with it. The easy
    # orbit's runs pass by the bound either way, so its values must not depend on its neighbour.
    fig9 = {"alpha": 0.3, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 1e-4, "lambda": 1.0, "gamma": 1.0, "Omega": 3.0}
    opts = {"transient_periods": 20, "periods": 30, "samples": 5, "check": "none", "duration": "fixed"}
    easy = dict(fig9, F=0.05, x0=0.1, v0=0.0)
    alone = rk.simulate(easy, opts, tangents=tangents)
    assert alone["refinement"] == 1 and alone["regime"] != rk.Regime.ESCAPED
    pair = rk.simulate(dict(fig9, F=np.array([0.05, 10.0]), x0=np.array([0.1, 2.9]), v0=np.array([0.0, 2.9])), opts,
                       tangents=tangents)
    assert pair["refinement"][1] > 1  # the neighbour's runs failed the bound: its set computed estimates
    for key in ("x", "v", "lle", "lle2", "div_mean", "regime", "refinement"):
        np.testing.assert_array_equal(pair[key][0], alone[key], err_msg=key)


def test_a_long_orbit_gets_the_same_values_at_every_step_width():
    # Adaptive duration: as the short orbits of a group finish, its set steps at narrower widths
    # (lanes.STEP_WIDTHS: 64, 16, 4), copying and checking only those lanes; an orbit's
    # values must be those it gets alone (a set of one lane, width 4 throughout).
    fig7 = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
            "Omega": 1.2340425531914894, "x0": 0.5, "v0": 0.0}
    F = np.linspace(0.0, 3.0, 128)
    opts = {"periods": 300, "samples": 3, "check": "none", "max_transient_periods": 1500}
    batch = rk.simulate(dict(fig7, F=F), opts)
    runs = batch["periods_run"]
    longest = np.argsort(runs)[-3:]
    assert runs[longest].min() > 4 * np.median(runs)  # the set's other lanes were long done
    for i in (*longest, int(np.argsort(runs)[64])):
        alone = rk.simulate(dict(fig7, F=F[i]), opts)
        for key in ("x", "v", "lle", "lle2", "div_mean", "lle_stderr", "regime", "period", "periods_run",
                    "transient_periods", "window_periods", "refinement", "escape_time"):
            np.testing.assert_array_equal(alone[key], batch[key][i], err_msg=f"{key} of F={F[i]}")
