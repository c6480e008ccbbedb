"""Basin metrics on label grids with known values, and the final-state sensitivity flag.

Known values: a smooth boundary has uncertainty exponent alpha = 1 (Grebogi et al. 1983) and
basin entropy S_b proportional to the box side (S_b ~ eps^alpha, Daza et al. 2016), with at
most two outcomes per box, so S_bb <= ln 2; a (Cantor set) x (line) boundary has
alpha = 1 - ln 2/ln 3 = 0.369 and S_b ~ eps^0.369.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rayduff_kernels as rk
import scipy_model

CANTOR_ALPHA = 1 - math.log(2) / math.log(3)


def smooth(x, y):
    return (y > 0.5 + 0.2 * np.sin(2 * np.pi * x)).astype(np.int64)


def cantor(x, y, depth=40):
    """Label of x in [0, 1]: the parity of the depth of the middle-thirds gap holding x, so both
    labels accumulate at every point of the Cantor set (the boundary is Cantor set x line)."""
    x = np.asarray(x, dtype=np.float64).copy()
    lab = np.zeros(x.shape, dtype=np.int64)
    open_ = np.ones(x.shape, dtype=bool)
    for k in range(1, depth + 1):
        x3 = 3 * x
        d = np.floor(x3)
        gap = open_ & (d == 1)
        lab[gap] = k % 2
        open_ &= ~gap
        x = x3 - d
    return lab


def grid_labels(f, n):
    c = (np.arange(n) + 0.5) / n
    X, Y = np.meshgrid(c, c, indexing="ij")
    return f(X, Y)


@pytest.mark.timeout(60)
def test_a_smooth_boundary_has_uncertainty_exponent_one():
    s = rk.pair_sampling(smooth, (0, 0), (1, 1), np.logspace(-4, -2, 5), 100000, seed=1)
    fit = rk.uncertainty_exponent(s["eps"], s["n_uncertain"], s["n_pairs"])
    assert fit["decades"] > 1.99 and fit["alpha_stderr"] < 0.05
    assert abs(fit["alpha"] - 1.0) < 3 * fit["alpha_stderr"]


@pytest.mark.timeout(60)
def test_a_smooth_boundary_has_basin_entropy_linear_in_the_box_side_and_s_bb_below_ln2():
    """Boxes of 5 x 5 points on grids of 400, 800 and 1600 points a side: the box side halves each
    time, and S_b with it (alpha = 1); every boundary box holds two outcomes (S_bb <= ln 2, the
    ln 2 criterion does not call it fractal)."""
    S = [rk.basin_entropy(grid_labels(smooth, n), box=5) for n in (400, 800, 1600)]
    for a, b in zip(S, S[1:]):
        assert abs(math.log(a["S_b"] / b["S_b"]) / math.log(2) - 1.0) < 0.05
    for s in S:
        assert s["S_bb"] <= math.log(2) and not s["fractal_by_ln2"]
        assert s["n_boxes"] == (s["n_boxes"] ** 0.5) ** 2


@pytest.mark.timeout(60)
def test_a_cantor_boundary_has_exponent_one_minus_ln2_over_ln3():
    s = rk.pair_sampling(cantor, (0, 0), (1, 1), np.logspace(-7, -2, 11), 40000, seed=2)
    fit = rk.uncertainty_exponent(s["eps"], s["n_uncertain"], s["n_pairs"])
    assert fit["decades"] > 1.99 and fit["alpha_stderr"] < 0.03
    assert abs(fit["alpha"] - CANTOR_ALPHA) < max(3 * fit["alpha_stderr"], 0.03), fit
    # basin entropy on grids 5 * 3^k a side: box sides 3^-k, S_b ~ eps^alpha
    S = [rk.basin_entropy(grid_labels(cantor, 5 * 3 ** k), box=5)["S_b"] for k in (4, 5, 6)]
    for a, b in zip(S, S[1:]):
        assert abs(math.log(a / b) / math.log(3) - CANTOR_ALPHA) < 0.05


@pytest.mark.timeout(30)
def test_basin_entropy_of_a_box_is_its_gibbs_entropy():
    lab = np.zeros((10, 5), dtype=int)
    lab[:5, :2] = 1  # first box: 10 of 25 points are 1
    lab[5:, 0] = 2
    lab[5:, 1] = 3  # second box: 15 of 0, 5 of 2, 5 of 3
    s = rk.basin_entropy(lab, box=5)
    p1 = np.array([10, 15]) / 25
    p2 = np.array([15, 5, 5]) / 25
    e1, e2 = -(p1 * np.log(p1)).sum(), -(p2 * np.log(p2)).sum()
    assert s["n_boxes"] == 2 and s["n_boundary_boxes"] == 2
    assert abs(s["S_b"] - (e1 + e2) / 2) < 1e-12 and abs(s["S_bb"] - (e1 + e2) / 2) < 1e-12
    assert s["fractal_by_ln2"]  # the three-outcome box exceeds ln 2


@pytest.mark.timeout(30)
def test_the_fit_needs_two_decades_and_fractions_count_every_point():
    with pytest.raises(ValueError, match="two decades"):
        rk.uncertainty_exponent(np.array([1e-3, 3e-3, 1e-2]), np.array([5, 9, 20]), np.array([100, 100, 100]))
    lab = np.array([0, 0, 1, -1, -1, -1, 0, 1])
    sens = np.array([0, 1, 0, 0, 1, 0, 0, 0], dtype=np.int8)
    f = rk.basin_fractions(lab, sens)
    assert f["outcome"].tolist() == [-1, 0, 1] and f["count"].tolist() == [3, 3, 2]
    assert f["count_robust"].tolist() == [2, 2, 2] and f["n_robust"] == 6
    np.testing.assert_allclose(f["fraction_stderr"], np.sqrt(f["fraction"] * (1 - f["fraction"]) / 8))
    assert f["sensitive_fraction"] == 0.25


FIG15 = {"eps": 1.0, "mu": 1e-4, "beta": 0.5, "k1": 0.5, "k2": 0.5, "gamma": 1.0, "alpha": 0.3, "lambda": 1.0,
         "Omega": 3.0, "F": 10.0}


def _dop853_escapes(x0, v0, rtol, periods=300):
    rhs = scipy_model.rhs(FIG15)

    event = lambda t, y: max(abs(y[0]), abs(y[1])) - 1e5  # noqa: E731
    event.terminal = True
    s = solve_ivp(rhs, (0, periods * 2 * math.pi / 3), [x0, v0], method="DOP853", rtol=rtol, atol=1e-12, events=event)
    return s.status == 1


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_point_whose_outcome_is_a_sample_is_flagged_sensitive():
    """Fig. 15's parameters, 0.02 from the issue's item-5 point: our offset twin escapes while the
    point stays bounded, and DOP853 itself gives the point both outcomes (escape, bounded 300
    periods) over rtol 1e-9 .. 1e-13: its outcome is a sample. A point of the period-4
    basin, (2, 1.5), is not flagged, and DOP853 keeps it bounded at both tolerances."""
    pts = {"x0": np.array([-0.5548051817850326, 2.0]), "v0": np.array([-2.891216742336852, 1.5])}
    res = rk.final_state_sensitivity(dict(FIG15, **pts))
    assert res["sensitive"].tolist() == [1, 0]
    assert res["attractor"][0] >= 0 and res["twin_attractor"][0][0] == rk.ESCAPED_ID
    # which tolerance gives which outcome is itself a sample: it moved with scipy's release (with
    # 1.17.1 the point escapes at 1e-10 and 1e-13, not at 1e-11 where this test first saw it
    # escape); both outcomes occur over five tolerances
    outcomes = {_dop853_escapes(pts["x0"][0], pts["v0"][0], rtol) for rtol in (1e-9, 1e-10, 1e-11, 1e-12, 1e-13)}
    assert outcomes == {True, False}
    assert not _dop853_escapes(2.0, 1.5, 1e-11) and not _dop853_escapes(2.0, 1.5, 1e-12)
    # the points' results are simulate's, bit for bit: the twins ran beside them
    alone = rk.simulate(dict(FIG15, **pts))
    for k, a in alone.items():
        np.testing.assert_array_equal(a, res["points"][k], err_msg=k)


def cantor_grid(seed: int, n: int = 240, twin_eps: float = 1e-5):
    """A Cantor-set-x-line boundary sampled on an n x n grid of random phase and scale (the seed),
    with each point's twin at distance twin_eps along the diagonal: labels and twin flags."""
    rng = np.random.default_rng(seed)
    off, scale = rng.uniform(0, 1), rng.uniform(0.6, 0.9)
    c = (np.arange(n) + 0.5) / n
    X, Y = np.meshgrid(c, c, indexing="ij")

    def lab(x, y):
        return cantor((x * scale + off * (1 - scale)) % 1.0, y)

    labels = lab(X, Y)
    step = twin_eps / math.sqrt(2)
    return labels, lab(X + step, Y + step) != labels, 1.0 / n


@pytest.mark.timeout(120)
def test_the_grid_exponents_standard_error_covers_a_cantor_boundary():
    """20 Cantor grids of random phase and scale, known alpha = 1 - ln 2/ln 3: the estimate within
    its reported expanded uncertainty (alpha_u95, two standard errors) in at least 19, and within
    one standard error in about two thirds (at least 9: a 1-sigma error, not inflated), where the
    fit's own covariance (overlapping grid pairs counted as independent) covers far fewer."""
    within1 = within2 = fit1 = 0
    for seed in range(20):
        labels, differ, h = cantor_grid(seed)
        u = rk.grid_uncertainty_exponent(labels, (h, h), [1, 2, 4, 8, 16, 32], twin_differ=differ, twin_eps=1e-5,
                                         seed=seed)
        assert u["method"] == "fit" and u["alpha_stderr"] >= u["alpha_stderr_fit"]
        err = abs(u["alpha"] - CANTOR_ALPHA)
        within1 += err <= u["alpha_stderr"]
        assert u["alpha_u95"] == 2 * u["alpha_stderr"]
        within2 += err <= u["alpha_u95"]
        fit1 += err <= u["alpha_stderr_fit"]
    assert within2 >= 19 and within1 >= 9, (within1, within2, fit1)
    assert within1 > fit1


def test_a_smooth_grid_boundary_reads_alpha_one_with_its_bound():
    """A smooth boundary sampled on a 100 x 100 grid: the separations 1 .. 32 span 1.5 decades,
    too few to fit; the twins (1e-6 away) never differ and the grid's slope over its 1.5 decades is
    at least 0.8 (numpy's polyfit here; 1.3: the sine boundary's curvature shows at 32 cells): reported 1 with method smooth, not NaN. Without twins: NaN,
    method none."""
    n = 100
    c = (np.arange(n) + 0.5) / n
    X, Y = np.meshgrid(c, c, indexing="ij")
    labels = smooth(X, Y)
    differ = smooth(X + 1e-6, Y + 1e-6) != labels
    assert not differ.any()
    u = rk.grid_uncertainty_exponent(labels, (1 / n, 1 / n), [1, 2, 4, 8, 16, 32], twin_differ=differ,
                                     twin_eps=1e-6 * math.sqrt(2))
    assert u["method"] == "smooth" and u["alpha"] == 1.0
    f = u["differ"][1:] / u["pairs"][1:]
    slope = np.polyfit(np.log(u["eps"][1:]), np.log(f), 1, w=np.sqrt(u["pairs"][1:] * f / (1 - f)))[0]
    assert slope >= 0.8 and u["alpha_grid"] == pytest.approx(slope, rel=1e-9)
    # the bound by hand: at most 3/n of the n twins differ, against the grid's share at k = 1
    bound = math.log(f[0] / (3 / n ** 2)) / math.log(u["eps"][1] / u["eps"][0])
    assert u["alpha_lower_bound"] == pytest.approx(bound) and 0 < bound < 1
    none = rk.grid_uncertainty_exponent(labels, (1 / n, 1 / n), [1, 2, 4, 8, 16, 32])
    assert none["method"] == "none" and math.isnan(none["alpha"])
    with pytest.raises(ValueError, match="separations"):
        rk.grid_uncertainty_exponent(labels, (1 / n, 1 / n), [0, 200])
