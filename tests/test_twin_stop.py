"""Sensitivity twins that stop at their point's cycle (issue 20 item 3)."""

import numpy as np

import rayduff_kernels as rk
from rayduff_kernels.sensitivity import final_state_sensitivity

FIG15 = {"eps": 1.0, "mu": 1e-4, "beta": 0.5, "k1": 0.5, "k2": 0.5, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
         "Omega": 3.0, "F": 10.0}
AX = np.linspace(-3, 3, 8)
X0, V0 = np.meshgrid(AX, AX, indexing="ij")
PARAMS = dict(FIG15, x0=X0, v0=V0)
OPTS = {"check": "none"}


def test_stopped_twins_give_the_flags_and_ids_of_full_twins():
    fast = final_state_sensitivity(PARAMS, OPTS)
    full = final_state_sensitivity(PARAMS, OPTS, stop=False)
    pts = rk.simulate(PARAMS, OPTS)
    for k, a in pts.items():  # the points themselves: simulate's, bit for bit
        np.testing.assert_array_equal(fast["points"][k], a, err_msg=k)
    np.testing.assert_array_equal(fast["attractor"], full["attractor"])
    np.testing.assert_array_equal(fast["sensitive"], full["sensitive"])
    tw, tw_full = fast["twins"][0], full["twins"][0]
    stopped = tw["stopped"]
    periodic = pts["regime"] == int(rk.Regime.PERIODIC)
    assert stopped.any() and not tw_full["stopped"].any()
    # a stopped twin of a periodic point has its point's outcome and id
    own = stopped & periodic
    for k in ("regime", "period", "cycle", "tail", "lle", "lle2"):
        np.testing.assert_array_equal(tw[k][own], pts[k][own], err_msg=k)
    np.testing.assert_array_equal(fast["twin_attractor"][0][own], fast["attractor"][own])
    assert (fast["sensitive"][own] == 0).all()
    # the twin of an escaped point that stopped did so at a neighbour's cycle: it is on the
    # attractor its full run settled on (same id), and flagged
    borrowed = stopped & ~periodic
    assert borrowed.any() and (pts["regime"][borrowed] == int(rk.Regime.ESCAPED)).all()
    assert (tw_full["regime"][borrowed] == int(rk.Regime.PERIODIC)).all()
    np.testing.assert_array_equal(fast["twin_attractor"][0][borrowed], full["twin_attractor"][0][borrowed])
    assert (fast["sensitive"][borrowed] == 1).all()
    # a stopped twin ran fewer periods than its full run, and no window
    assert (tw["periods_run"][stopped] < tw_full["periods_run"][stopped]).all()
    assert (tw["window_periods"][stopped] == 0).all()
    # twins not stopped (escaped points', or twins that went elsewhere) ran as full twins do
    rest = ~stopped & ~periodic
    for k in ("regime", "period", "periods_run", "escape_time"):
        np.testing.assert_array_equal(tw[k][rest], tw_full[k][rest], err_msg=k)


def test_twins_borrow_no_cycle_across_other_parameters():
    # the grid above with each point's F its own (apart by 1e-12): a cycle found at other
    # parameters is no target, so the twins of escaped points that reach a cycle run in full
    r = final_state_sensitivity(dict(PARAMS, F=10.0 + 1e-12 * np.arange(X0.size).reshape(X0.shape)), OPTS)
    pts, tw = r["points"], r["twins"][0]
    periodic = pts["regime"] == int(rk.Regime.PERIODIC)
    assert ((pts["regime"] == int(rk.Regime.ESCAPED)) & (tw["regime"] == int(rk.Regime.PERIODIC))).any()
    assert not (tw["stopped"] & ~periodic).any()
