"""Brute-force up/down sweep by simulation, against scipy DOP853 and harmonic balance."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rayduff_kernels.harmonic_balance import harmonic_balance
from rayduff_kernels.model import resolve_fields
from rayduff_kernels.options import ScanOptions
from rayduff_kernels.rhs import ROW, acc, coefficient_rows
from rayduff_kernels.sweep import amplitude_sweep

FIG1 = dict(alpha=0.0, beta=0.5, k1=0.5, k2=0.5, mu=0.5, eps=1.0, Omega=1.0, **{"lambda": 1.0})


def simulate(params, y0, periods=200, average=20):
    """scipy DOP853: steady (max-min)/2, (max+min)/2 of x over the last `average` periods."""
    _, table = resolve_fields(params)
    c, W = coefficient_rows(table)[:, 0].copy(), float(table[ROW["Omega"], 0])
    T = 2 * np.pi / W

    def blowup(t, y):
        return 1e3 - max(abs(y[0]), abs(y[1]))

    blowup.terminal = True
    t_eval = np.linspace((periods - average) * T, periods * T, 200 * average + 1)
    sol = solve_ivp(lambda t, y: [y[1], acc(y[0], y[1], math.cos(W * t), *c)], (0, periods * T), y0,
                    method="DOP853", rtol=1e-9, atol=1e-11, t_eval=t_eval, events=blowup)
    if sol.status == 1:
        return math.nan, math.nan, True
    x = sol.y[0]
    return 0.5 * (x.max() - x.min()), 0.5 * (x.max() + x.min()), False


def test_gamma_plus_one_follows_the_hb_branch():
    params = {**FIG1, "gamma": 1.0, "x0": 0.0, "v0": 0.0}
    F = np.array([0.05, 0.1, 0.15, 0.2, 0.2226])
    out = amplitude_sweep(params, "F", F)
    assert all(out[k].shape == (5,) for k in ("up_A", "up_xi", "down_A", "down_xi", "up_escaped", "down_escaped"))
    assert not out["up_escaped"].any() and not out["down_escaped"].any()
    # one attractor: no hysteresis
    np.testing.assert_allclose(out["up_A"], out["down_A"], atol=1e-6)
    hb = harmonic_balance({k: v for k, v in params.items() if k not in ("x0", "v0")}, "F", F)
    A_hb = np.where(hb["stable"], hb["A"], np.nan)
    assert np.all(np.sum(hb["stable"], axis=1) == 1)
    A_hb = np.nanmax(A_hb, axis=1)
    np.testing.assert_allclose(out["up_A"], A_hb, rtol=0.03)
    # the notes' DOP853 simulation at F = 0.2226: A = 0.512 (their offset -0.036 is the time
    # mean of x; the sweep's offset is (max + min)/2, compared with DOP853's here)
    assert abs(out["up_A"][-1] - 0.512) < 2e-3
    A, xi, escaped = simulate({**params, "F": 0.2226}, [0.0, 0.0])
    assert not escaped and abs(out["up_A"][-1] - A) < 1e-3 * A and abs(out["up_xi"][-1] - xi) < 1e-3


def test_gamma_minus_one_hysteresis_window():
    # Fig. 1 parameters, gamma = -1: the in-well orbit around x = +1 is followed up to the
    # jump (escape) near F = 0.49; coming down after the escape, the sweep restarts from
    # (x0, v0) = (-1, 0), which escapes until F = 0.42: a window where up and down differ.
    params = {**FIG1, "gamma": -1.0, "x0": -1.0, "v0": 0.0}
    F = np.round(np.arange(0.40, 0.5001, 0.01), 4)
    out = amplitude_sweep(params, "F", F)
    window = ~out["up_escaped"] & out["down_escaped"]
    assert np.all(window[(F >= 0.43) & (F <= 0.47)])
    assert np.all(out["up_xi"][~out["up_escaped"]] > 0.5)          # in the x > 0 well
    assert out["up_escaped"][-1] and out["down_escaped"][-1]         # beyond the jump
    assert not out["down_escaped"][0]
    # independent: at F = 0.45 (-1, 0) escapes, while the orbit in the x > 0 well is bounded
    _, _, escaped = simulate({**params, "F": 0.45}, [-1.0, 0.0])
    assert escaped
    A, xi, escaped = simulate({**params, "F": 0.45}, [1.0, 0.0])
    i = int(np.argmin(np.abs(F - 0.45)))
    assert not escaped and abs(out["up_A"][i] - A) < 0.01 * A and abs(out["up_xi"][i] - xi) < 0.01


def test_escape_restarts_from_the_initial_state():
    params = {**FIG1, "gamma": 1.0, "x0": 0.0, "v0": 0.0}
    out = amplitude_sweep(params, "F", [0.1, 5.0, 0.1], transient_periods=50, average_periods=10)
    assert list(out["up_escaped"]) == [False, True, False]
    assert list(out["down_escaped"]) == [False, True, False]
    assert np.isnan(out["up_A"][1]) and np.isnan(out["down_xi"][1])
    # the same value from the same start gives exactly the same result
    assert out["up_A"][2] == out["up_A"][0] and out["down_A"][0] == out["up_A"][0]
    _, _, escaped = simulate({**params, "F": 5.0}, [0.0, 0.0], periods=50)
    assert escaped


def test_options_set_the_step():
    params = {k: v for k, v in FIG1.items() if k != "Omega"} | {"gamma": 1.0, "x0": 0.0, "v0": 0.0}
    out = amplitude_sweep(params, "Omega", [1.0, 0.5], ScanOptions(max_step=0.01, min_steps_per_period=100),
                          transient_periods=1, average_periods=1)
    assert list(out["steps_per_period"]) == [math.ceil(2 * math.pi / 0.01), math.ceil(4 * math.pi / 0.01)]
    out = amplitude_sweep(params, "Omega", [1.0], ScanOptions(max_step=1.0, min_steps_per_period=200),
                          transient_periods=1, average_periods=1)
    assert list(out["steps_per_period"]) == [200]


@pytest.mark.parametrize(
    "params, axis, values, field",
    [
        ({}, "nonsense", [1.0], "'nonsense'"),
        ({}, "F", [1.0, np.nan], "'F'"),
        ({}, "Omega", [1.0, 0.0], "'Omega'"),
        ({"beta": math.inf}, "F", [1.0], "'beta'"),
    ],
)
def test_bad_input_names_the_field(params, axis, values, field):
    with pytest.raises(ValueError, match=field):
        amplitude_sweep(params, axis, values)
