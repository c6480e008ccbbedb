"""Attractors of a basin: identification, the chunking-invariant merge, bit-identical lanes.

The case: a symmetric double-well Duffing with Rayleigh damping (gamma = -1, beta = k1 = k2 =
alpha = 0), forced at half the Melnikov threshold of its homoclinic tangle (F_c ~ 0.21 for linear
damping 0.25 at Omega = 1.2), so its basin boundaries are smooth: a period-1 orbit in each well
coexists with escape. (At F = 0.2 the boundary is fractal: DOP853 at rtol 1e-12 and 1e-13
disagree on 9 of 40 random points.) References are
computed here with scipy's DOP853: Newton shooting on the period map for each attractor's
cycle and its multipliers, and single trajectories integrated to their end.
"""

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rayduff_kernels as rk

import double_well_dop853 as dw

WELLS = {**dw.WELLS, "F": 0.1}
T = dw.T
rhs = dw.rhs(WELLS["F"])  # DOP853's reference vector field








def grid(n, shift=0.0):
    h = 3.0 / (n - 1)
    x0, v0 = np.meshgrid(np.linspace(-1.5, 1.5, n) + shift * h, np.linspace(-0.8, 0.8, n) + shift * 1.6 / (n - 1),
                         indexing="ij")
    return x0.ravel(), v0.ravel()


@pytest.fixture(scope="module")
def basin():
    x0, v0 = grid(30)
    r = rk.simulate(dict(WELLS, x0=x0, v0=v0))
    (ids,), cat = rk.identify(r)
    return x0, v0, r, ids, cat


@pytest.fixture(scope="module")
def sensitive():
    x0, v0 = grid(30)
    return rk.final_state_sensitivity(dict(WELLS, x0=x0, v0=v0))["sensitive"]


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_two_coexisting_attractors_confirmed_by_dop853(basin, sensitive):
    x0, v0, r, ids, cat = basin
    tab = rk.catalogue_table(cat)
    assert list(tab["kind"]) == [rk.Regime.PERIODIC] * 2 and list(tab["period"]) == [1, 1]
    assert np.unique(r["periods_run"]).size > 10  # durations differ within every block
    fixed = []
    for a in range(2):
        rep = tab["representative"][a, 0]
        z, mu = dw.cycle_point(WELLS["F"], rep, iterations=8)
        assert np.all(np.abs(mu) < 1)  # attracting
        assert np.abs(rep - z).max() < rk.ScanOptions().check_sample_tol * (1 + np.abs(z).max())
        # the model is symmetric under (x, t) -> (-x, t + T/2): both wells' cycles have one multiplier set
        assert abs(tab["lle"][a] - math.log(np.abs(mu).max()) / T) < 1e-5
        fixed.append(z)
    assert np.abs(fixed[0] - fixed[1]).max() > 0.5  # two distinct attractors, one per well
    assert fixed[0][0] * fixed[1][0] < 0
    # single trajectories integrated to their end by DOP853 agree with their ids (none is flagged
    # sensitive: the boundary is smooth)
    assert sensitive.sum() == 0
    rng = np.random.default_rng(3)
    for i in rng.choice(x0.size, 8, replace=False):
        event = lambda t, y: max(abs(y[0]), abs(y[1])) - 1e5  # noqa: E731
        event.terminal = True
        s = solve_ivp(rhs, (0, 400 * T), [x0[i], v0[i]], method="DOP853", rtol=1e-10, atol=1e-12, events=event)
        if ids[i] == rk.ESCAPED_ID:
            assert s.status == 1
        else:
            assert s.status == 0
            end = solve_ivp(rhs, (0, 400 * T), [x0[i], v0[i]], method="DOP853", rtol=1e-10, atol=1e-12,
                            t_eval=[400 * T]).y[:, -1]
            assert np.abs(end - fixed[ids[i]]).max() < 1e-3


@pytest.mark.timeout(120)
def test_fractions_have_standard_errors_that_cover_an_independent_grid(basin):
    """The basin fractions of the grid and of a second grid shifted by half a spacing agree within
    three combined standard errors; with escape and unsettled they account for every point."""
    _, _, _, _, cat = basin
    tab = rk.catalogue_table(cat)
    n = tab["n_points"]
    assert tab["count"].sum() + cat["n_escaped"][0] + cat["n_unsettled"][0] == n
    np.testing.assert_allclose(tab["fraction_stderr"], np.sqrt(tab["fraction"] * (1 - tab["fraction"]) / n))
    x1, v1 = grid(30, shift=0.5)
    (ids1,), cat1 = rk.identify(rk.simulate(dict(WELLS, x0=x1, v0=v1)))
    tab1 = rk.catalogue_table(cat1)
    assert tab1["count"].size == 2
    for a in range(2):
        assert np.abs(tab["representative"][a, 0] - tab1["representative"][a, 0]).max() < 1e-3
        bound = 3 * math.hypot(tab["fraction_stderr"][a], tab1["fraction_stderr"][a])
        assert abs(tab["fraction"][a] - tab1["fraction"][a]) < bound


def _blocks(x0, v0, order, size, threads=1):
    parts = [order[lo:lo + size] for lo in range(0, order.size, size)]

    def run(sel):
        r = rk.simulate(dict(WELLS, x0=x0[sel], v0=v0[sel]))
        (i,), c = rk.identify(r)
        return sel, r, i, c

    with ThreadPoolExecutor(threads) as pool:
        done = list(pool.map(run, parts))
    return done


@pytest.mark.timeout(180)
def test_ids_and_results_do_not_depend_on_blocks_order_or_workers(basin):
    """Global ids from merged block catalogues equal the whole grid's, for two block sizes, shuffled
    points, catalogues merged in any order and blocks computed by two threads at once; every
    point's outputs are bit-identical to the whole grid's (lanes, batches, neighbours and
    durations differ)."""
    x0, v0, full, ids, cat = basin
    rng = np.random.default_rng(0)
    for size, threads in ((64, 1), (100, 2)):
        order = rng.permutation(x0.size)
        done = _blocks(x0, v0, order, size, threads)
        perm = rng.permutation(len(done))
        merged, maps = rk.merge([done[k][3] for k in perm])
        glob = np.empty(x0.size, dtype=np.int64)
        for m, k in zip(maps, perm):
            sel, r, i, _ = done[k]
            glob[sel] = rk.relabel(i, m)
            for key, arr in r.items():
                np.testing.assert_array_equal(arr, full[key][sel], err_msg=key)
        np.testing.assert_array_equal(glob, ids)
        for key in merged:
            np.testing.assert_array_equal(merged[key], cat[key], err_msg=key)


@pytest.mark.timeout(60)
def test_a_cycle_sampled_at_another_phase_is_the_same_attractor():
    """A period-3 cycle given with its points rotated (another sampling phase) and perturbed far
    below cycle_tol is one attractor; cycles of different periods or cells apart are not."""
    cyc = np.array([[0.5, 1.0], [1.5, -0.2], [-0.7, 0.3]])
    K = 8

    def result(cycles, periods):
        tail = np.full((len(cycles), K, 2), np.nan)
        for i, c in enumerate(cycles):
            tail[i, K - len(c):] = c
        n = len(cycles)
        return {"regime": np.full(n, rk.Regime.PERIODIC, dtype=np.int8), "period": np.array(periods, dtype=np.int16),
                "tail": tail, "lle": np.full(n, -0.1), "lle2": np.full(n, -0.2)}

    r = result([cyc, np.roll(cyc, 1, axis=0) + 1e-5, np.roll(cyc, 2, axis=0), cyc + 0.5, cyc[:1]], [3, 3, 3, 3, 1])
    (ids,), cat = rk.identify(r, {"max_period": 8, "attractor_points": 8})
    assert ids[0] == ids[1] == ids[2] and len({ids[0], ids[3], ids[4]}) == 3
    # canonical order: the period-1 cycle first, then period 3 by their smallest cell
    assert ids[4] == 0 and rk.catalogue_table(cat)["period"].tolist() == [1, 3, 3]
    np.testing.assert_array_equal(rk.catalogue_table(cat)["representative"][ids[0], 0], cyc[2])
