"""Bifurcations located along branches, each against a brute-force reference computed here:
a fold against a scan of the shooting residual, a period doubling against the parameter at
which simulated strobe samples split in two, a Neimark-Sacker point against the decay and
growth of a perturbation under scipy's DOP853, and a codimension-two fold curve against
one-parameter continuation.

Fig. 1 parameters (eps = 1, alpha = 0, beta = k1 = k2 = mu = 0.5, lambda = 1, Omega = 1),
F varied. Findings on the issue's statements (all at 315 RK4 steps per period, whose
half-step relocation moves every point below by < 5e-9):

- gamma = -1, the x ~ +1 branch from the equilibrium at F = 0 loses stability by a period
  doubling at F = 0.454083 (issue: "near F = 0.46") and folds back at F = 0.964575
  (issue: "near F = 0.95"); just before the fold a second period doubling at F = 0.964237
  restabilises it, so it is stable again on 0.964237 < F < 0.964575.
- gamma = +1, the branch from the equilibrium loses stability at a Neimark-Sacker point at
  F = 0.417200, multipliers -0.5963 +- 0.8027i (rotation 0.3524 turns per period).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

import rayduff_kernels as rk
from rayduff_kernels.continuation import continue_bifurcation, continue_orbit, seed_from_state
from rayduff_kernels.model import resolve_fields
from rayduff_kernels.rhs import coefficient_rows
from rayduff_kernels.single import advance

FIG1 = dict(alpha=0.0, beta=0.5, k1=0.5, k2=0.5, mu=0.5, eps=1.0, Omega=1.0, **{"lambda": 1.0})


def accel(x, v, t, P):
    """x'' of the model (paper Eq. 1), spelled out independently of rhs.py."""
    eps, W = P["eps"], P["Omega"]
    return (P["F"] * math.cos(W * t) - eps * P["mu"] * (1 - v * v) * v - eps * P["beta"] * v * v
            - eps * P["k1"] * v * x - eps * P["k2"] * v * v * x - (P["gamma"] + P["alpha"] * math.cos(W * t)) * x
            - P["lambda"] * x ** 3)


def well_branch(gamma, **kw):
    seed = seed_from_state({**FIG1, "gamma": gamma, "F": 0.0}, 1.0 if gamma < 0 else 0.0, 0.0)
    return continue_orbit(seed, "F", (0.0, 2.0), **kw)


@pytest.mark.timeout(120)
def test_fold_against_a_brute_force_scan_of_the_shooting_residual():
    """gamma = -1: the fold of the x ~ +1 branch. Reference: for each F, whether the
    residual |Phi(z) - z| of the plain RK4 map (single.advance, same 315 steps) has a zero
    in a box around the orbit, found by a 41 x 41 grid search polished by least_squares;
    the fold is the F where zeros stop existing, bracketed by bisection on that test."""
    br = well_branch(-1.0)
    folds = [b for b in br.bifurcations if b.kind == "fold"]
    assert len(folds) == 1
    fold = folds[0]
    assert abs(fold.multipliers[0] - 1) < 1e-8 and abs(fold.multipliers[1].imag) == 0
    assert fold.bracket[1] - fold.bracket[0] <= 1e-9 and fold.resolved == 1
    n = br.steps_per_period
    xs = np.linspace(fold.x - 0.15, fold.x + 0.15, 41)
    vs = np.linspace(fold.v - 0.15, fold.v + 0.15, 41)

    def residual_min(F):
        _, t = resolve_fields({**FIG1, "gamma": -1.0, "F": F})
        c = np.ascontiguousarray(coefficient_rows(t)[:, 0])

        def r(z):
            x1, v1, escaped = advance(z[0], z[1], c, 1.0, n, 1, 1e5)
            return np.array([1e3, 1e3]) if escaped else np.array([x1 - z[0], v1 - z[1]])

        grid = np.array([[np.linalg.norm(r((x, v))) for v in vs] for x in xs])
        i, j = np.unravel_index(np.argmin(grid), grid.shape)
        sol = least_squares(r, [xs[i], vs[j]], xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
        return float(np.linalg.norm(r(sol.x)))

    def exists(F):
        return residual_min(F) < 1e-10

    Fs = np.arange(0.955, 0.9751, 1e-3)
    found = [exists(F) for F in Fs]
    k = found.index(False)
    assert k > 0 and all(found[:k]) and not any(found[k:])
    lo, hi = Fs[k - 1], Fs[k]
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if exists(mid) else (lo, mid)
    # beyond the fold the residual's minimum grows linearly: zero-crossing of a line fit
    # beyond `hi` gives a second, bisection-free estimate
    d = np.array([2e-6, 4e-6, 6e-6])
    m = np.array([residual_min(hi + x) for x in d])
    slope, icpt = np.polyfit(hi + d, m, 1)
    F_line = -icpt / slope
    # measured: continuation 0.964575180644, bisection [0.9645751805902, 0.9645751806498],
    # line fit 0.9645751806257
    assert lo - 1e-10 <= fold.value <= hi + 1e-10, (fold.value, lo, hi)
    assert abs(fold.value - F_line) < 1e-9, (fold.value, F_line)


@pytest.mark.timeout(180)
def test_period_doubling_against_the_split_of_brute_force_strobe_samples():
    """gamma = -1: the first period doubling of the x ~ +1 branch. Reference: simulate (the
    batch kernel, 320 steps per period by its own step ladder) on a fixed F grid; below the
    doubling the samples repeat every period, above they alternate between two values whose
    squared split d^2 grows linearly with F - F_pd (pitchfork of the second iterate): a
    quadratic fit of d^2 against F gives F_pd at its root."""
    br = well_branch(-1.0, stop_at=("period_doubling",))
    pd = br.bifurcations[-1]
    assert pd.kind == "period_doubling" and abs(pd.multipliers[0] + 1) < 1e-8
    below = np.array([0.448, 0.451])
    above = np.linspace(0.4555, 0.4585, 7)
    F = np.r_[below, above]
    opts = {"transient_periods": 1500, "periods": 64, "samples": 64, "check": "none", "duration": "fixed"}
    out = rk.simulate({**FIG1, "gamma": -1.0, "F": F, "x0": pd.x + 0.01, "v0": pd.v}, opts, tangents=0)
    x = out["x"]
    one = np.max(np.abs(x[:, 1:] - x[:, :-1]), axis=1)   # period-1 test
    two = np.max(np.abs(x[:, 2:] - x[:, :-2]), axis=1)   # period-2 test
    assert np.all(one[:2] < 1e-9)                        # below: a single point
    assert np.all(two[2:] < 1e-9) and np.all(one[2:] > 1e-3)  # above: two points
    # a settled period-2 point of the simulation seeds the period-2 orbit (the two
    # discretisations, 320 and 315 steps, differ by ~1e-9 here)
    two_seed = rk.seed_from_samples({**FIG1, "gamma": -1.0, "F": above[0]}, x[2], out["v"][2], 2)
    assert two_seed.period == 2 and abs(two_seed.x - x[2, -1]) < 1e-7 and abs(two_seed.v - out["v"][2, -1]) < 1e-7
    assert np.max(np.abs(two_seed.multipliers)) < 1
    d2 = (x[2:, -1] - x[2:, -2]) ** 2
    coef = np.polyfit(above - 0.457, d2, 2)
    roots = np.roots(coef) + 0.457
    F_bf = float(roots[np.argmin(np.abs(roots - 0.455))].real)
    assert 0.451 < F_bf < 0.4555
    # measured: continuation 0.4540826135, brute force 0.4540824746 (the fit's error; the
    # two step counts, 315 and 320, move the point by ~4e-9)
    assert abs(pd.value - F_bf) < 1e-6, (pd.value, F_bf)


@pytest.mark.timeout(180)
def test_neimark_sacker_point_decay_versus_growth_under_dop853():
    """gamma = +1: the branch from the equilibrium loses stability where its complex pair
    of multipliers leaves the unit circle. Reference: the orbits 0.01 before and after,
    perturbed by 1e-5 and integrated 120 periods by DOP853 (rtol 1e-11): the perturbation
    decays before and grows after, at the rate log|mu| per period the multipliers give."""
    br = well_branch(1.0, values=[])
    ns = [b for b in br.bifurcations if b.kind == "neimark_sacker"]
    assert len(ns) == 1
    p = ns[0]
    mu = p.multipliers
    assert abs(abs(mu[0]) - 1) < 1e-8 and abs(mu[0].imag) > 0.1 and mu[0] == np.conj(mu[1])
    assert p.bracket[1] - p.bracket[0] <= 1e-9 and p.resolved == 1
    assert bool(br.stable[0]) and not bool(br.stable[-1])
    around = continue_orbit(rk.seed_from_state(p.params, p.x, p.v), "F", (p.value - 0.011, p.value + 0.011),
                            values=[p.value - 0.01, p.value + 0.01])
    around = continue_orbit(rk.seed_from_state(p.params, p.x, p.v), "F", (p.value - 0.011, p.value + 0.011),
                            values=[p.value - 0.01], direction=-1).values_found + around.values_found
    assert len(around) == 2
    rates = []
    for q in around:
        P = {**{k.name: k.default for k in rk.PARAMETERS}, **q.params}
        T = 2 * math.pi / P["Omega"]
        N = 120
        sol = solve_ivp(lambda t, y: [y[1], accel(y[0], y[1], t, P)], (0, N * T), [q.x + 1e-5, q.v],
                        method="DOP853", rtol=1e-11, atol=1e-14, t_eval=np.arange(N + 1) * T)
        dist = np.hypot(sol.y[0] - q.x, sol.y[1] - q.v)
        slope = np.polyfit(np.arange(N + 1), np.log(dist), 1)[0]
        rates.append((slope, math.log(abs(q.multipliers[0])), dist[-10:].mean() / dist[:10].mean()))
    (s_lo, l_lo, ratio_lo), (s_hi, l_hi, ratio_hi) = rates
    assert l_lo < 0 < l_hi
    assert ratio_lo < 0.1 and ratio_hi > 10
    # measured: rates -0.03672 and +0.03645 per period against log|mu| = -0.03678, +0.03622
    assert abs(s_lo - l_lo) < 0.05 * abs(l_lo) and abs(s_hi - l_hi) < 0.05 * abs(l_hi)


@pytest.mark.timeout(180)
def test_codim2_fold_curve_in_F_Omega_against_one_parameter_continuation():
    """gamma = -1: the fold of the x ~ +1 branch followed in (F, Omega) from Omega = 1 to
    both sides, its F at three Omega against the fold found by one-parameter continuation
    in F at that Omega (measured: F = 0.885301 at Omega = 0.9, 0.980787 at 1.02, 1.046738 at
    1.1), both at 400 steps per period."""
    br = well_branch(-1.0, stop_at=("fold",))
    fold = br.bifurcations[-1]
    assert fold.kind == "fold"
    checks = [0.9, 1.02, 1.1]
    opts = {"steps_per_period": 400}  # one discretisation for the curve and the branches
    up = continue_bifurcation(fold, "Omega", (0.85, 1.15), values=checks, options=opts)
    down = continue_bifurcation(fold, "Omega", (0.85, 1.15), direction=-1, values=checks, options=opts)
    assert up.stop_reason == down.stop_reason == "bound"
    assert np.all(np.abs(up.multipliers[:, 0] - 1) < 1e-7)
    assert up.values[0, 1] == 1.0 and up.values[-1, 1] == 1.15 and down.values[-1, 1] == 0.85
    curve = {round(p.value, 12): p.params["F"] for p in up.values_found + down.values_found}
    assert sorted(curve) == checks
    for W in checks:
        seed = seed_from_state({**FIG1, "gamma": -1.0, "F": 0.0, "Omega": W}, 1.0, 0.0)
        one = continue_orbit(seed, "F", (0.0, 2.0), options=opts)
        f = [b.value for b in one.bifurcations if b.kind == "fold" and b.value > 0.8]
        assert len(f) == 1
        assert abs(curve[W] - f[0]) < 1e-10, (W, curve[W], f[0])  # measured: <= 7e-12


@pytest.mark.timeout(180)
@pytest.mark.parametrize("gamma, kind", [(-1.0, "period_doubling"), (1.0, "neimark_sacker")])
def test_codim2_period_doubling_and_neimark_sacker_curves(gamma, kind):
    """The first period doubling (gamma = -1) and the Neimark-Sacker point (gamma = +1)
    followed in (F, Omega): at Omega = 1.07 the curve's F against the point found by
    one-parameter continuation in F there (measured: agree to 1e-13), the multipliers on the
    curve at -1 or on the unit circle. Decreasing Omega, the Neimark-Sacker curve ends where
    its pair becomes real: a 1:2 resonance (double multiplier -1) at Omega = 0.95407,
    F = 0.51685, checked here by the multipliers at the located point."""
    opts = {"steps_per_period": 400}
    x0 = 1.0 if gamma < 0 else 0.0
    seed = seed_from_state({**FIG1, "gamma": gamma, "F": 0.0}, x0, 0.0, options=opts)
    p = continue_orbit(seed, "F", (0.0, 2.0), stop_at=(kind,), options=opts).bifurcations[-1]
    up = continue_bifurcation(p, "Omega", (0.9, 1.1), values=[1.07], options=opts)
    assert up.stop_reason == "bound" and up.valid.all()
    if kind == "period_doubling":
        assert np.all(np.abs(up.multipliers[:, 0] + 1) < 1e-7)
    else:
        assert np.all(np.abs(np.abs(up.multipliers) - 1) < 1e-7) and np.all(np.abs(up.multipliers.imag) > 0)
    (q,) = up.values_found
    s = seed_from_state({**FIG1, "gamma": gamma, "F": 0.0, "Omega": 1.07}, x0, 0.0, options=opts)
    one = continue_orbit(s, "F", (0.0, 2.0), stop_at=(kind,), options=opts).bifurcations[-1]
    assert one.kind == kind and abs(one.value - q.params["F"]) < 1e-10
    down = continue_bifurcation(p, "Omega", (0.9, 1.1), direction=-1, options=opts)
    if kind == "neimark_sacker":
        assert down.stop_reason == "invalid" and not down.valid[-1] and down.valid[:-1].all()
        (r,) = down.special_points
        assert r.kind == "resonance_1_2" and np.all(np.abs(r.multipliers + 1) < 1e-6)
        assert abs(r.value - 0.95407) < 1e-4 and abs(r.params["F"] - 0.51685) < 1e-4
    else:
        assert down.stop_reason == "bound" and down.special_points == ()


@pytest.mark.timeout(180)
def test_branch_point_of_a_symmetric_system_from_both_of_its_branches():
    """With beta = k1 = alpha = 0 the model is symmetric under x -> -x, t -> t + T/2, and the
    symmetric orbit grown from the saddle (0, 0) loses its symmetry at a pitchfork: a branch
    point (multiplier +1, the parameter not turning: measured F = 1.136470). The asymmetric
    orbit grown from (1, 0) reaches the same point from the other branch of the pitchfork
    (there det(M - I) keeps its sign and the parameter turns) and goes on to the mirror
    orbits, ending at the mirror equilibrium (-1, 0). Reference: DOP853 over half a period,
    A(z) = |z + Phi_{T/2}(z)| (zero exactly for a symmetric orbit): zero on the symmetric
    branch, and on the asymmetric one growing like sqrt(F_bp - F) (pitchfork).

    316 steps per period: an even count, so that the discrete map keeps the symmetry exactly
    (half a period is a whole number of steps; with 315 the pitchfork is imperfect at the
    RK4 error). The two locations agree to 1.4e-8 in F but only to ~5e-5 in x: at a branch
    point the Jacobian [M - I | g] has rank one, so the tangent (and with it the parameter
    component whose zero locates the point on the asymmetric branch) is ill-defined near it;
    its error is the Newton residual over the distance to the point."""
    SYM = dict(FIG1, gamma=-1.0, beta=0.0, k1=0.0)
    opts = {"steps_per_period": 316}
    sym = continue_orbit(seed_from_state({**SYM, "F": 0.0}, 0.0, 0.0, options=opts), "F", (0.0, 2.0), values=[1.0],
                         options=opts)
    bps = [b for b in sym.bifurcations if b.kind == "branch_point"]
    assert len(bps) == 1
    bp = bps[0]
    # measured 1.4e-7: the corrector's bordered matrix is itself singular at a branch point
    assert abs(bp.multipliers[0] - 1) < 1e-6
    i = bp.index
    assert sym.tangent[i, 2] * sym.tangent[i + 1, 2] > 0  # no turn
    asym = continue_orbit(seed_from_state({**SYM, "F": 0.0}, 1.0, 0.0, options=opts), "F", (0.0, 2.0),
                          values=[bp.value - 4e-3, bp.value - 1e-3], options=opts)
    bps2 = [b for b in asym.bifurcations if b.kind == "branch_point"]
    assert len(bps2) == 1
    i2 = bps2[0].index
    assert asym.tangent[i2, 2] * asym.tangent[i2 + 1, 2] < 0  # a turn, with the multiplier touching +1
    assert abs(bps2[0].multipliers[0] - 1) < 1e-6
    assert abs(bps2[0].value - bp.value) < 1e-7
    assert abs(bps2[0].x - bp.x) < 1e-4 and abs(bps2[0].v - bp.v) < 1e-4
    assert asym.stop_reason == "bound" and abs(asym.offset[-1] + 1) < 1e-9 and asym.values[-1] == 0.0

    def asymmetry(p):
        P = {**{k.name: k.default for k in rk.PARAMETERS}, **p.params}
        sol = solve_ivp(lambda t, y: [y[1], accel(y[0], y[1], t, P)], (0, math.pi / P["Omega"]), [p.x, p.v],
                        method="DOP853", rtol=1e-12, atol=1e-13)
        return math.hypot(p.x + sol.y[0, -1], p.v + sol.y[1, -1])

    assert len(sym.values_found) >= 2  # before the branch point and after the folds beyond it
    # symmetric within the RK4 orbit's error amplified over half a period (~ sqrt|mu|);
    # measured 2.8e-9, 5.3e-8, 1.1e-6 at |mu| = 27, 128, 3186
    assert all(asymmetry(p) < 1e-7 * (1 + abs(p.multipliers[0]) ** 0.5) for p in sym.values_found)
    far = [asymmetry(p) for p in asym.values_found if abs(p.value - (bp.value - 4e-3)) < 1e-12]
    near = [asymmetry(p) for p in asym.values_found if abs(p.value - (bp.value - 1e-3)) < 1e-12]
    assert len(far) == len(near) == 2                  # one orbit and its mirror image
    assert min(near) > 1e-3
    ratio = np.mean(far) / np.mean(near)
    assert abs(ratio - 2.0) < 0.02, ratio              # sqrt(4e-3 / 1e-3); measured 2.0003


@pytest.mark.timeout(120)
def test_gamma_minus_one_restabilises_just_before_its_fold():
    """gamma = -1: between the second period doubling (F = 0.964237) and the fold
    (F = 0.964575) the x ~ +1 orbit is stable again. Reference: simulate started 1e-3 off the
    orbit settles on it at F = 0.9644 (inside the window) and leaves it at F = 0.9641 (below,
    where a multiplier is < -1)."""
    br = well_branch(-1.0, values=[0.9641, 0.9644])
    kinds = [(b.kind, round(b.value, 6)) for b in br.bifurcations]
    assert kinds == [("period_doubling", 0.454083), ("period_doubling", 0.964237), ("fold", 0.964575)]
    first = {round(p.value, 6): p for p in reversed(br.values_found)}  # the crossing before the fold
    inside, below = first[0.9644], first[0.9641]
    assert np.max(np.abs(inside.multipliers)) < 1 and below.multipliers[0].real < -1
    out = rk.simulate({**inside.params, "F": np.array([0.9644, 0.9641]), "x0": np.array([inside.x, below.x]) + 1e-3,
                       "v0": np.array([inside.v, below.v])}, {"transient_periods": 600, "check": "none", "duration": "fixed"}, tangents=0)
    assert int(out["period"][0]) == 1 and np.max(np.abs(out["x"][0] - inside.x)) < 1e-8
    assert np.min(np.abs(out["x"][1] - below.x)) > 1e-3
