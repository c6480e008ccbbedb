"""Basin integrity measures (GIM, LIM, IF) against closed forms and a brute-force count.

The closed forms: a disc basin of radius R has LIM = R at its centre, R - d at a point d from
its centre, and IF = R; a half-plane basin inside a square window has IF = half the window's
width on its side (the window's edge is a boundary). The dynamical one: the Rayleigh
oscillator x'' + eps mu (1 - x'^2) x' + x = 0 with small mu has, by first-order averaging, an
unstable limit cycle of amplitude 2/sqrt(3) around the stable origin (the average of
(1 - r^2 sin^2) r^2 sin^2 over a cycle vanishes at r^2 = 4/3): orbits inside decay, orbits
outside grow and escape, so the origin's basin is the disc of that radius.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import rayduff_kernels as rk


def disc_labels(xs, c, R):
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    return np.where(np.hypot(X - c[0], Y - c[1]) < R, 0, -1)


def test_a_disc_basin_has_lim_and_if_equal_to_its_radius():
    xs = np.linspace(-1.0, 1.0, 101)
    h = xs[1] - xs[0]
    c, R = (0.1, -0.2), 0.6
    lab = disc_labels(xs, c, R)
    d = 0.3
    for point, lim in (((c[0], c[1]), R), ((c[0] + d, c[1]), R - d)):
        m = rk.integrity_measures(lab, xs, xs, [0], [np.array([point])])
        assert abs(m["lim"][0] - lim) <= h, (point, m["lim"])
        assert abs(m["integrity_factor"][0] - R) <= h
        assert math.hypot(m["if_x"][0] - c[0], m["if_y"][0] - c[1]) <= h
        assert m["resolution"] == pytest.approx(h)
        assert abs(m["gim"][0] - math.pi * R ** 2 / 4.0) <= 2 * math.pi * R * h / 4.0  # area within a perimeter x h
    # a cycle visiting two points: the disc must be safe around each, so the smaller radius
    m = rk.integrity_measures(lab, xs, xs, [0], [np.array([c, (c[0], c[1] + d), (np.nan, np.nan)])])
    assert abs(m["lim"][0] - (R - d)) <= h


def test_the_window_edge_bounds_the_integrity_factor():
    xs = np.linspace(-1.0, 1.0, 81)
    h = xs[1] - xs[0]
    X, _ = np.meshgrid(xs, xs, indexing="ij")
    lab = np.where(X < 0, 3, 7)  # the basin of 3: x < 0, a strip 1 wide inside the window
    m = rk.integrity_measures(lab, xs, xs, [3, 7], [np.array([[-0.5, 0.0]]), np.array([[0.5, 0.9]])])
    assert abs(m["integrity_factor"][0] - 0.5) <= h and abs(m["integrity_factor"][1] - 0.5) <= h
    assert abs(m["lim"][0] - 0.5) <= h
    assert abs(m["lim"][1] - 0.1) <= h  # 0.1 from the window's top edge
    m = rk.integrity_measures(lab, xs, xs, [3], [np.array([[-1.5, 0.0]])])
    assert np.isnan(m["lim"][0])  # an attractor outside the window: no disc can be shown safe


def test_riddling_erodes_the_integrity_factor_not_the_area():
    """A disc basin peppered with 1 % points of another outcome: its area barely changes, its
    largest safe disc shrinks; IF equals a brute-force search over every basin point."""
    xs = np.linspace(-1.0, 1.0, 61)
    h = xs[1] - xs[0]
    lab = disc_labels(xs, (0.0, 0.0), 0.8)
    clean = rk.integrity_measures(lab, xs, xs, [0], [np.zeros((1, 2))])
    rng = np.random.default_rng(4)
    inside = np.flatnonzero(lab.ravel() == 0)
    lab.ravel()[rng.choice(inside, size=inside.size // 100, replace=False)] = 5
    m = rk.integrity_measures(lab, xs, xs, [0], [np.zeros((1, 2))])
    assert m["gim"][0] > 0.98 * clean["gim"][0]
    assert m["integrity_factor"][0] < 0.6 * clean["integrity_factor"][0]
    # brute force: each basin point's distance to the nearest point of another outcome or of the
    # frame one step outside the window
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    ext = np.r_[xs[0] - h, xs, xs[-1] + h]
    EX, EY = np.meshgrid(ext, ext, indexing="ij")
    frame = np.ones(EX.shape, dtype=bool)
    frame[1:-1, 1:-1] = lab != 0
    ox, oy = EX[frame], EY[frame]
    best = max(np.hypot(ox - px, oy - py).min() for px, py in zip(X[lab == 0], Y[lab == 0]))
    assert m["integrity_factor"][0] == pytest.approx(best - 0.5 * h, abs=1e-12)


def test_a_point_in_another_basin_has_lim_zero_and_bad_input_is_named():
    xs = np.linspace(0.0, 1.0, 11)
    lab = np.zeros((11, 11), dtype=int)
    lab[5, 5] = 1
    m = rk.integrity_measures(lab, xs, xs, [0, 2], [np.array([[0.5, 0.5]]), np.zeros((0, 2))])
    assert m["lim"][0] == 0.0
    assert m["gim"][1] == 0.0 and m["integrity_factor"][1] == 0.0  # an attractor no grid point reaches
    with pytest.raises(ValueError, match="labels: shape"):
        rk.integrity_measures(lab[:, :5], xs, xs, [0], [np.zeros((1, 2))])
    with pytest.raises(ValueError, match="x: must be increasing and evenly spaced"):
        rk.integrity_measures(lab, xs[::-1], xs, [0], [np.zeros((1, 2))])
    with pytest.raises(ValueError, match="points: one array"):
        rk.integrity_measures(lab, xs, xs, [0, 1], [np.zeros((1, 2))])


@pytest.mark.timeout(300)
def test_the_rayleigh_oscillators_basin_is_the_disc_inside_its_unstable_cycle():
    xs = np.linspace(-1.5, 1.5, 41)
    h = xs[1] - xs[0]
    X, V = np.meshgrid(xs, xs, indexing="ij")
    params = {"eps": 1.0, "mu": 0.02, "beta": 0.0, "k1": 0.0, "k2": 0.0, "gamma": 1.0, "alpha": 0.0,
              "lambda": 0.0, "F": 0.0, "Omega": 1.0, "x0": X, "v0": V}
    out = rk.simulate(params, {"escape_radius": 3.0}, tangents=0)
    at_origin = (out["regime"] == int(rk.Regime.PERIODIC)) & (np.abs(out["x"][..., -1]) < 1e-3) & \
        (np.abs(out["v"][..., -1]) < 1e-3)
    lab = np.where(at_origin, 0, rk.ESCAPED_ID)
    R = 2.0 / math.sqrt(3.0)
    m = rk.integrity_measures(lab, xs, xs, [0], [np.zeros((1, 2))])
    assert abs(m["lim"][0] - R) <= h and abs(m["integrity_factor"][0] - R) <= h, (m, R)
