"""Basin metrics from outcome labels: fractions, basin entropy and the uncertainty exponent (pure numpy).

Labels are integers per point: attractor ids (>= 0), with escape (-1) and unsettled (-2) as
outcomes of their own (:mod:`rayduff_kernels.attractors`); any integers work.

* :func:`basin_fractions`: each outcome's share of the points with its binomial standard error
  sqrt(f (1 - f) / n) (the points taken as a sample of the region), over all points and over
  the points not flagged as sensitive.
* :func:`basin_entropy` (Daza, Wagemakers, Georgeot, Guéry-Odelin, Sanjuán, Sci. Rep. 6,
  31416, 2016): the grid is cut into boxes of ``box`` x ``box`` points (5 x 5 in the paper;
  incomplete boxes at the edges are left out); box i has outcome fractions p_ij and entropy
  S_i = sum_j p_ij ln(1/p_ij) (natural logarithm). S_b = mean of S_i over the N boxes; S_bb =
  mean over the N_b boxes holding more than one outcome. Conventions checked against the
  paper: with box side eps, S_b ~ n eps^alpha ln m (alpha the uncertainty exponent), so for a
  smooth boundary (alpha = 1) S_b -> 0 linearly in eps; S_bb is bounded by ln 2 wherever at
  most two outcomes meet (each boundary box of a smooth boundary between two basins holds two),
  which is why S_bb > ln 2 proves a fractal boundary (their "ln 2 criterion", sufficient only).
  S_bb of a smooth boundary does not tend to 0: it stays near the mean entropy of a box cut by
  a line (1/2 for a uniform cut position, many points per box).
* :func:`uncertainty_exponent` (Grebogi, McDonald, Ott, Yorke, Phys. Lett. A 99, 415, 1983):
  from the fraction f(eps) of perturbed pairs whose outcomes differ, f ~ eps^alpha, alpha
  fitted by weighted least squares of ln f on ln eps (weights n f / (1 - f), the inverse
  binomial variance of ln f), over at least two decades of eps; its standard error from the
  fit's covariance, inflated by sqrt(chi^2 / dof) when the points scatter more than binomially.
  alpha = D - d: 1 for a smooth boundary in the plane, 1 - ln 2/ln 3 = 0.369 for (Cantor set) x
  (line). :func:`pair_sampling` draws the pairs for a label function.
* :func:`grid_uncertainty_exponent`: the same fit from a label grid (pairs of grid points k cells
  apart along the diagonal, and optionally each point's twin at a small offset), with a standard
  error that does not count overlapping pairs as independent: a bootstrap over square tiles of
  the grid (spatially correlated pairs resampled together) combined with a jackknife over the
  separations (how much the slope depends on the range of eps, which a tile bootstrap cannot
  see: a Cantor boundary's f(eps) oscillates log-periodically, and which phase of it a grid
  samples is a bias of its own). On Cantor grids of random phase and scale (tests) the
  estimate lay within this standard error of 1 - ln 2/ln 3 in 12 of 20 seeds and within two in
  20 of 20: a 1-sigma error, neither optimistic (the fit's own covariance: 8 of 20 within one)
  nor inflated. Where the fit has too few usable separations, the twins show no differing pair
  (their f(eps0) = 0 drops out of the log fit) and the grid's own sets, fitted over one decade
  or more, give a slope of at least :data:`SMOOTH_BOUND`, the boundary is smooth at the grid's
  resolution: alpha is reported as 1 (alpha <= 1 in the plane) with the method ``smooth``, its
  standard error the grid slope's (at least its distance from 1), and the lower bound the zero
  count gives; otherwise NaN with the method ``none``.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

__all__ = ["basin_fractions", "binomial_share", "basin_entropy", "uncertainty_exponent", "grid_uncertainty_exponent",
           "UNCERTAINTY_METHODS", "pair_sampling"]

#: How :func:`grid_uncertainty_exponent` came by its alpha (the flag values of the stored method).
UNCERTAINTY_METHODS = ("fit", "smooth", "none")
#: The smallest lower bound on alpha, from a pair set with no differing pair, that reads "smooth".
SMOOTH_BOUND = 0.8


def basin_fractions(labels: np.ndarray, sensitive: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Share of each outcome: ``labels`` (any shape, int); ``sensitive`` (same shape, bool or
    the int8 flag with 1 = sensitive) optional. Returns ``outcome`` (sorted unique labels),
    ``count``, ``fraction``, ``fraction_stderr`` over all points, ``n``; and with
    ``sensitive``: ``count_robust``, ``fraction_robust``, ``fraction_stderr_robust`` over the
    points not flagged, ``n_robust``, and ``sensitive_fraction`` (with its standard error)."""
    lab = np.asarray(labels).ravel()
    outcome = np.unique(lab)
    out = _shares(lab, outcome)
    if sensitive is not None:
        flag = np.asarray(sensitive).ravel() == 1
        r = _shares(lab[~flag], outcome)
        out.update({f"{k}_robust": v for k, v in r.items() if k != "outcome"})
        s, se = binomial_share(int(flag.sum()), lab.size)
        out["sensitive_fraction"], out["sensitive_fraction_stderr"] = np.float64(s), np.float64(se)
    return out


def binomial_share(count, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The share f = ``count`` / ``n`` (a count or an array of them, of ``n`` points) and its
    binomial standard error sqrt(f (1 - f) / n), the points taken as a sample; both NaN where
    ``n`` is 0. Returns float64 arrays of ``count``'s shape (0-d for a number)."""
    count = np.asarray(count)
    n = int(n)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = count / n if n else np.full(count.shape, np.nan)
        se = np.sqrt(f * (1 - f) / n) if n else np.full(count.shape, np.nan)
    return f, se


def _shares(lab: np.ndarray, outcome: np.ndarray) -> dict[str, np.ndarray]:
    n = lab.size
    count = np.array([(lab == o).sum() for o in outcome], dtype=np.int64)
    f, se = binomial_share(count, n)
    return {"outcome": outcome, "count": count, "fraction": f, "fraction_stderr": se, "n": np.int64(n)}


def basin_entropy(labels: np.ndarray, box: int = 5) -> dict[str, float]:
    """Basin entropy S_b and boundary basin entropy S_bb of a 2-D label grid (boxes of
    ``box`` x ``box`` points). Returns ``S_b``, ``S_bb`` (NaN without boundary boxes),
    ``n_boxes`` (N), ``n_boundary_boxes`` (N_b) and ``fractal_by_ln2`` (S_bb > ln 2)."""
    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise ValueError("labels: must be a 2-D grid")
    if not (isinstance(box, (int, np.integer)) and box >= 1):
        raise ValueError(f"box: must be a positive integer, got {box!r}")
    nx, ny = lab.shape[0] // box, lab.shape[1] // box
    if nx == 0 or ny == 0:
        raise ValueError(f"labels: the grid {lab.shape} holds no box of {box} x {box} points")
    blocks = lab[: nx * box, : ny * box].reshape(nx, box, ny, box).transpose(0, 2, 1, 3).reshape(nx * ny, box * box)
    s = np.sort(blocks, axis=1)
    # run lengths of equal labels within each box: the outcome counts
    starts = np.ones(s.shape, dtype=bool)
    starts[:, 1:] = s[:, 1:] != s[:, :-1]
    n_out = starts.sum(axis=1)
    idx = np.flatnonzero(starts.ravel())
    ends = np.r_[idx[1:], s.size]
    counts = (ends - idx).astype(np.float64)
    p = counts / (box * box)
    ent = -p * np.log(p)
    box_of = np.repeat(np.arange(nx * ny), n_out)
    S = np.bincount(box_of, weights=ent, minlength=nx * ny)
    boundary = n_out > 1
    S_b = float(S.mean())
    S_bb = float(S[boundary].mean()) if boundary.any() else math.nan
    return {"S_b": S_b, "S_bb": S_bb, "n_boxes": int(nx * ny), "n_boundary_boxes": int(boundary.sum()),
            "fractal_by_ln2": bool(S_bb > math.log(2)) if boundary.any() else False}


def uncertainty_exponent(eps: np.ndarray, n_uncertain: np.ndarray, n_pairs: np.ndarray,
                         min_decades: float = 2.0) -> dict[str, float]:
    """alpha and its standard error from f(eps) = n_uncertain / n_pairs at each eps (1-D arrays).

    Points with no uncertain pair (f = 0) or all pairs uncertain carry no information on the
    log scale and are left out; at least three must remain, spanning >= ``min_decades`` decades
    of eps (``ValueError`` otherwise). Returns ``alpha``, ``alpha_stderr``, ``prefactor`` (f at
    eps = 1 by the fit), ``chi2_dof``, ``decades``, ``points``."""
    eps = np.asarray(eps, dtype=np.float64)
    k = np.asarray(n_uncertain, dtype=np.float64)
    n = np.asarray(n_pairs, dtype=np.float64)
    if not (eps.shape == k.shape == n.shape and eps.ndim == 1):
        raise ValueError("eps, n_uncertain, n_pairs: must be 1-D arrays of one length")
    if np.any(eps <= 0) or not np.all(np.isfinite(eps)):
        raise ValueError("eps: must be positive and finite")
    f = k / n
    use = (k > 0) & (k < n)
    if use.sum() < 3:
        raise ValueError(f"n_uncertain: needs at least 3 values of eps with 0 < f < 1, got {int(use.sum())}")
    x = np.log(eps[use])
    y = np.log(f[use])
    w = n[use] * f[use] / (1 - f[use])
    decades = float((x.max() - x.min()) / math.log(10))
    if decades < min_decades - 1e-9:
        words = {1.0: "one", 2.0: "two"}.get(float(min_decades), f"{min_decades:g}")
        raise ValueError(f"eps: the fit needs at least {words} decades of eps, got {decades:.2f}")
    W = w.sum()
    xm = (w * x).sum() / W
    ym = (w * y).sum() / W
    sxx = (w * (x - xm) ** 2).sum()
    alpha = (w * (x - xm) * (y - ym)).sum() / sxx
    b = ym - alpha * xm
    dof = x.size - 2
    chi2 = float((w * (y - b - alpha * x) ** 2).sum())
    scale = max(1.0, chi2 / dof) if dof > 0 else 1.0
    se = math.sqrt(scale / sxx)
    return {"alpha": float(alpha), "alpha_stderr": se, "prefactor": float(math.exp(b)),
            "chi2_dof": chi2 / dof if dof > 0 else math.nan, "decades": decades, "points": int(x.size)}


def pair_sampling(label: Callable[[np.ndarray, np.ndarray], np.ndarray], lo: tuple[float, float],
                  hi: tuple[float, float], eps: np.ndarray, n_pairs: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Perturbed-pair sampling of a label function ``label(x, y) -> labels`` over the rectangle
    ``lo`` .. ``hi``: for each eps, ``n_pairs`` uniform random points and twins at distance eps
    in a uniformly random direction (twins kept inside the rectangle by reflection). Returns
    ``eps``, ``n_uncertain`` (pairs with different labels) and ``n_pairs``, ready for
    :func:`uncertainty_exponent`. ``seed`` fixes the draw (numpy's PCG64)."""
    rng = np.random.default_rng(seed)
    eps = np.asarray(eps, dtype=np.float64)
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    k = np.zeros(eps.size, dtype=np.int64)
    for i, e in enumerate(eps):
        p = lo_a + (hi_a - lo_a) * rng.random((n_pairs, 2))
        th = 2 * math.pi * rng.random(n_pairs)
        q = p + e * np.stack([np.cos(th), np.sin(th)], axis=1)
        q = np.where(q < lo_a, 2 * lo_a - q, q)
        q = np.where(q > hi_a, 2 * hi_a - q, q)
        k[i] = int((np.asarray(label(p[:, 0], p[:, 1])) != np.asarray(label(q[:, 0], q[:, 1]))).sum())
    return {"eps": eps, "n_uncertain": k, "n_pairs": np.full(eps.size, n_pairs, dtype=np.int64)}


def _tile_counts(differ: np.ndarray, valid: np.ndarray, tile: int) -> tuple[np.ndarray, np.ndarray]:
    """Differing and total pairs per square tile of ``tile`` points (a pair counts in the tile of
    its first point): (n_tiles,) each."""
    nx, ny = differ.shape
    ty = -(-ny // tile)
    ii, jj = np.meshgrid(np.arange(nx) // tile, np.arange(ny) // tile, indexing="ij")
    t = (ii * ty + jj).ravel()
    n_tiles = (-(-nx // tile)) * ty
    v = valid.ravel()
    return (np.bincount(t[v], weights=differ.ravel()[v], minlength=n_tiles),
            np.bincount(t[v], minlength=n_tiles).astype(np.float64))


def _fit_or_none(eps, k, n, min_decades: float = 2.0):
    try:
        return uncertainty_exponent(eps, k, n, min_decades)
    except ValueError:
        return None


#: The coverage factor of the uncertainty exponent's expanded uncertainty (``alpha_u95``): an
#: interval of +- 2 standard errors holds the true value about 95 % of the time (GUM, k = 2).
COVERAGE_FACTOR = 2.0


def grid_uncertainty_exponent(labels: np.ndarray, spacing: tuple[float, float], separations,
                              twin_differ: np.ndarray | None = None, twin_checked: np.ndarray | None = None,
                              twin_eps: float | None = None, n_boot: int = 200, seed: int = 0) -> dict:
    """The uncertainty exponent of a 2-D label grid, with an honest standard error.

    ``labels`` (nx, ny) int; ``spacing`` (hx, hy) the grid step in each axis; ``separations``
    the pair sets' offsets k (cells along the diagonal: pairs (i, j), (i + k, j + k), eps =
    k * hypot(hx, hy)); optional twins: ``twin_differ`` (nx, ny) bool, whether a point's twin
    at distance ``twin_eps`` reached another outcome, over the points ``twin_checked`` (bool;
    default all). Returns ``eps``, ``pairs``, ``differ`` (the pair sets, the twins' first),
    ``alpha``, ``alpha_stderr`` (tile bootstrap over ``n_boot`` draws from numpy's
    ``default_rng(seed)``, combined in quadrature with a jackknife over the pair sets),
    ``alpha_stderr_fit`` (the fit's own), ``alpha_u95`` (the expanded uncertainty: coverage
    factor 2 times ``alpha_stderr``, an interval alpha +- alpha_u95 of about 95 %), ``method``
    (a :data:`UNCERTAINTY_METHODS` entry), ``alpha_lower_bound`` (method smooth: the bound; else NaN).

    DESIGN CHOICE: the standard error is a 1-sigma error, so the true exponent lies outside
    alpha +- alpha_stderr about one time in three (tests/test_basin_metrics.py: 12 of 20 Cantor
    grids inside it); a reader who wants "the exponent is in this interval" wants the expanded
    uncertainty (GUM's U = k u, k = 2), reported beside it rather than an inflated standard error
    (20 of the 20 grids inside it)."""
    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise ValueError("labels: must be a 2-D grid")
    hx, hy = (float(h) for h in spacing)
    if not (hx > 0 and hy > 0):
        raise ValueError("spacing: both steps must be positive")
    ks = [int(k) for k in separations]
    if any(k < 1 or k >= min(lab.shape) for k in ks):
        raise ValueError(f"separations: each must be a whole number of cells in 1..{min(lab.shape) - 1}")
    tile = -(-min(lab.shape) // 8)  # 8 x 8 tiles (a pair counts in its first point's)
    sets_d, sets_n, eps = [], [], []
    if twin_differ is not None:
        checked = np.ones(lab.shape, dtype=bool) if twin_checked is None else np.asarray(twin_checked, dtype=bool)
        d, n = _tile_counts(np.asarray(twin_differ, dtype=bool), checked, tile)
        sets_d.append(d)
        sets_n.append(n)
        eps.append(float(twin_eps))
    for k in ks:
        pad = np.zeros(lab.shape, dtype=bool)
        valid = np.zeros(lab.shape, dtype=bool)
        pad[:-k, :-k] = lab[:-k, :-k] != lab[k:, k:]
        valid[:-k, :-k] = True
        d, n = _tile_counts(pad, valid, tile)
        sets_d.append(d)
        sets_n.append(n)
        eps.append(k * math.hypot(hx, hy))
    D, N, eps = np.array(sets_d), np.array(sets_n), np.asarray(eps)
    differ, pairs = D.sum(axis=1), N.sum(axis=1)
    out = {"eps": eps, "pairs": pairs.astype(np.int64), "differ": differ.astype(np.int64), "alpha": math.nan,
           "alpha_stderr": math.nan, "alpha_stderr_fit": math.nan, "alpha_u95": math.nan, "method": "none",
           "alpha_lower_bound": math.nan}
    fit = _fit_or_none(eps, differ, pairs)
    if fit is None:
        out.update(_smooth(eps, differ, pairs, twin_differ is not None))
        out["alpha_u95"] = COVERAGE_FACTOR * out["alpha_stderr"]
        return out
    rng = np.random.default_rng(seed)
    boot = []
    for _ in range(n_boot):
        pick = rng.integers(0, D.shape[1], D.shape[1])
        g = _fit_or_none(eps, D[:, pick].sum(axis=1), N[:, pick].sum(axis=1))
        if g is not None:
            boot.append(g["alpha"])
    jack = []
    for i in range(eps.size):
        keep = np.arange(eps.size) != i
        g = _fit_or_none(eps[keep], differ[keep], pairs[keep])
        if g is not None:
            jack.append(g["alpha"])
    var = float(np.var(boot)) if len(boot) > 1 else fit["alpha_stderr"] ** 2
    if len(jack) > 1:
        jack = np.asarray(jack)
        var += (jack.size - 1) / jack.size * float(((jack - jack.mean()) ** 2).sum())
    se = max(math.sqrt(var), fit["alpha_stderr"])
    out.update(alpha=fit["alpha"], alpha_stderr=se, alpha_stderr_fit=fit["alpha_stderr"],
               alpha_u95=COVERAGE_FACTOR * se, method="fit")
    return out


def _smooth(eps, differ, pairs, twins: bool) -> dict:
    """Method ``smooth``: the twins (set 0) show no differing pair, and the grid's own sets
    (fitted over one decade or more, too few for the standard fit) give a slope of at least
    :data:`SMOOTH_BOUND`; else nothing. The zero count bounds alpha from below too (at most 3/n
    twins differ, 95 %, against the grid's share at its smallest separation with one): reported
    as ``alpha_lower_bound``."""
    if not (twins and pairs[0] > 0 and differ[0] == 0):
        return {}
    grid = _fit_or_none(eps[1:], differ[1:], pairs[1:], min_decades=1.0)
    if grid is None or not grid["alpha"] >= SMOOTH_BOUND:
        return {}
    j = 1 + int(np.flatnonzero(differ[1:] > 0)[0])
    bound = math.log((differ[j] / pairs[j]) / (3.0 / pairs[0])) / math.log(eps[j] / eps[0])
    return {"alpha": 1.0, "alpha_stderr": max(grid["alpha_stderr"], 1.0 - min(grid["alpha"], 1.0)),
            "method": "smooth", "alpha_lower_bound": float(bound), "alpha_grid": grid["alpha"]}
