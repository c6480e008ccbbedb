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
    # only twins of periodic points stop, and a stopped twin has its point's outcome and id
    assert not (stopped & ~periodic).any()
    for k in ("regime", "period", "cycle", "tail", "lle", "lle2"):
        np.testing.assert_array_equal(tw[k][stopped], pts[k][stopped], err_msg=k)
    np.testing.assert_array_equal(fast["twin_attractor"][0][stopped], fast["attractor"][stopped])
    assert (fast["sensitive"][stopped] == 0).all()
    # a stopped twin ran fewer periods than its full run, and no window
    assert (tw["periods_run"][stopped] < tw_full["periods_run"][stopped]).all()
    assert (tw["window_periods"][stopped] == 0).all()
    # twins not stopped (escaped points', or twins that went elsewhere) ran as full twins do
    rest = ~stopped & ~periodic
    for k in ("regime", "period", "periods_run", "escape_time"):
        np.testing.assert_array_equal(tw[k][rest], tw_full[k][rest], err_msg=k)
