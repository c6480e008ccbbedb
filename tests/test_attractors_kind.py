"""The attractors kind: attractors followed along a parameter, born and dying where an independent method says.

The case: the symmetric double well with Rayleigh damping of tests/test_attractors.py (gamma =
-1, lambda = 1, eps = 1, mu = 0.25, beta = k1 = k2 = alpha = 0, Omega = 1.2), F swept over
[0.098, 0.134]. Each well holds a small period-1 orbit (grown from its equilibrium at F = 0)
and, above a fold, a large one; the continuation engine (Newton shooting on the period map,
pseudo-arclength: another method than the kind's simulations) follows the small orbit's
branch from F = 0 and finds its two folds: the small orbit dies at F = 0.123652 (the branch
turns back, unstable) and the large one is born at F = 0.105073 (it turns forward again,
stable). The kind's attractors must die and be born between the values bracketing those folds,
and scipy's DOP853 confirms it at the bracketing values: Newton shooting on DOP853's period
map converges to each attractor's strobe point, with multipliers inside the unit circle, on
the side where it exists; on the other side, DOP853 started from that point leaves it.
"""

from __future__ import annotations

import math

import httpx
import numpy as np
import pytest
import xarray as xr
from scipy.integrate import solve_ivp

import rayduff_kernels as rk
from rayduff_kernels.continuation import continue_orbit, seed_from_state
from worker.kinds.attractors import follow, ic_grid
from worker.planning import plan
from worker.spec import ScanSpec

import double_well_dop853 as dw

pytestmark = pytest.mark.timeout(300)

WELLS = dw.WELLS
T = dw.T
F_VALUES = [round(0.098 + 0.006 * k, 3) for k in range(7)]  # 0.098, 0.104, ..., 0.134
REQUEST = {"params": WELLS, "axes": {"F": {"values": F_VALUES}},
           "options": {"x0_min": -1.5, "x0_max": 1.5, "v0_min": -1.5, "v0_max": 1.5, "ic_x0_num": 8, "ic_v0_num": 8}}








def dop853_strobe(F, z, periods):
    """DOP853's strobe point after ``periods`` forcing periods from z (None if it escaped)."""
    event = lambda t, y: max(abs(y[0]), abs(y[1])) - 1e5  # noqa: E731
    event.terminal = True
    s = solve_ivp(dw.rhs(F), (0, periods * T), z, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=[periods * T],
                  events=event)
    return None if s.status == 1 else s.y[:, -1]


def compute(spec, chunk_points):
    """The kind's chunk tasks and its reduce, run directly (no store): the dataset's variables."""
    the_plan = plan(spec, chunk_points)
    parts = [spec.kind_obj.compute_block(spec, block, lambda: False) for _, block in the_plan]
    whole = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return the_plan.n_chunks, whole, follow(whole, spec.axes["F"], spec.options["max_attractors"],
                                            spec.options["match_distance"], ic_grid(spec.options))


@pytest.fixture(scope="module")
def folds():
    """The small orbit's branch from the right well's equilibrium at F = 0: its two folds."""
    seed = seed_from_state({**WELLS, "F": 0.0}, 1.0, 0.0)
    br = continue_orbit(seed, "F", (0.0, 0.2))
    found = [b for b in br.bifurcations if b.kind == "fold"]
    assert len(found) == 2  # measured: 0.1236516683, then 0.1050732541
    death, birth = found
    assert death.value > birth.value
    return death, birth


@pytest.fixture(scope="module")
def direct():
    spec = ScanSpec.parse("attractors", REQUEST)
    return spec, compute(spec, spec.options["chunk_points"])


def _track_nearest(out, i, point):
    """The id of the attractor at value index i whose strobe set is nearest to ``point``."""
    stored = np.flatnonzero(np.nan_to_num(out["attractor_fraction"][i], nan=0.0) > 0)
    d = [rk.strobe_set_distance(np.stack([out["attractor_x"][i, a], out["attractor_v"][i, a]], -1), [point]) for a in stored]
    return int(stored[int(np.argmin(d))])


def test_attractors_die_and_are_born_at_the_folds_confirmed_by_dop853(direct, folds):
    spec, (n_chunks, chunks, out) = direct
    F = np.asarray(F_VALUES)
    death, birth = folds
    assert n_chunks > 1
    # four period-1 attractors in all: two small ones from the start, two large ones born later
    assert int(out["attractors_followed"]) == 4
    assert np.all(out["attractor_period"][np.nan_to_num(out["attractor_fraction"], nan=0.0) > 0] == 1)
    # every value's fractions (and escape, unsettled) account for every initial condition
    total = np.nansum(out["attractor_fraction"], axis=1) + chunks["escaped_fraction"] + chunks["unsettled_fraction"]
    np.testing.assert_allclose(total, 1.0, rtol=0, atol=1e-12)
    for fold, dies in ((death, True), (birth, False)):
        # the value index on the fold's existing side, and the attractor nearest the fold's orbit there
        k = int(np.searchsorted(F, fold.value))  # F[k-1] < fold < F[k]
        here, there = (k - 1, k) if dies else (k, k - 1)
        a = _track_nearest(out, here, (fold.x, fold.v))
        if dies:
            assert out["last_value"][a] == F[here] and out["died_before"][a] == F[there]
            assert out["last_value"][a] < fold.value < out["died_before"][a]
        else:
            assert out["first_value"][a] == F[here] and out["born_after"][a] == F[there]
            assert out["born_after"][a] < fold.value < out["first_value"][a]
        # the twin in the other well (the model is symmetric under x -> -x, t -> t + T/2) too
        twin = [b for b in range(4) if b != a and out["attractor_x"][here, b, 0] * out["attractor_x"][here, a, 0] < 0
                and abs(out["attractor_fraction"][here, b] - out["attractor_fraction"][here, a]) < 0.2
                and (out["died_before"][b] == F[there] if dies else out["born_after"][b] == F[there])]
        assert len(twin) == 1
        # DOP853: where the kind finds it, a stable period-1 orbit at its strobe point ...
        rep = np.array([out["attractor_x"][here, a, 0], out["attractor_v"][here, a, 0]])
        z, mu = dw.cycle_point(F[here], rep, rtol=1e-11, atol=1e-12)
        assert np.all(np.abs(mu) < 1)
        assert np.abs(rep - z).max() < 1e-3 * (1 + np.abs(z).max())
        # ... and across the fold, DOP853 from that point leaves it, for an attractor the kind finds there
        end = dop853_strobe(F[there], rep, 400)
        assert end is not None and np.hypot(*(end - rep)) > 0.1
        landed = _track_nearest(out, there, end)
        reached = np.array([out["attractor_x"][there, landed, 0], out["attractor_v"][there, landed, 0]])
        assert np.abs(end - reached).max() < 1e-3 and landed != a


def test_ids_do_not_depend_on_the_chunking(direct):
    spec, (n_chunks, chunks, out) = direct
    one, chunks1, out1 = compute(spec, len(F_VALUES))
    assert one == 1 and n_chunks > 1
    for name in out:
        np.testing.assert_array_equal(out1[name], out[name], err_msg=name)
    for name in chunks:
        np.testing.assert_array_equal(chunks1[name], chunks[name], err_msg=name)


def test_integrity_along_the_parameter_by_brute_force(direct):
    """Each value's LIM: from the attractor's strobe points to the nearest initial condition of
    another outcome (or the window's edge, half a step beyond the outer points), less half a
    step; 0 where the attractor is not found; IF at least LIM."""
    spec, (_, _, out) = direct
    x, v = ic_grid(spec.options)
    hx, hv = x[1] - x[0], v[1] - v[0]
    h = max(hx, hv)
    X, V = np.meshgrid(x, v, indexing="ij")
    assert float(out["integrity_resolution"]) == pytest.approx(h)
    n_ids = int(out["attractors_followed"])
    for i in range(len(F_VALUES)):
        ids = out["attractor"][i].reshape(x.size, v.size)
        for a in range(n_ids):
            if not (out["attractor_fraction"][i, a] > 0):
                assert out["attractor_lim"][i, a] == 0.0 and out["attractor_integrity_factor"][i, a] == 0.0
                continue
            other = ids != a
            lim = np.inf
            for px, pv in zip(out["attractor_x"][i, a], out["attractor_v"][i, a]):
                if not (np.isfinite(px) and np.isfinite(pv)):
                    continue
                edge = min(px - x[0] + hx / 2, x[-1] + hx / 2 - px, pv - v[0] + hv / 2, v[-1] + hv / 2 - pv) + h / 2
                near = np.hypot(X[other] - px, V[other] - pv).min() if other.any() else np.inf
                lim = min(lim, min(edge, near) - h / 2)
            ix, iv = int(np.clip(np.rint((out["attractor_x"][i, a, 0] - x[0]) / hx), 0, x.size - 1)), \
                int(np.clip(np.rint((out["attractor_v"][i, a, 0] - v[0]) / hv), 0, v.size - 1))
            expected = max(lim, 0.0) if ids[ix, iv] == a else 0.0
            if out["attractor_period"][i, a] > 1:
                continue  # a cycle's other points fall in other cells: checked by the basin kind's test
            assert out["attractor_lim"][i, a] == pytest.approx(expected, abs=1e-12), (i, a)
            assert out["attractor_integrity_factor"][i, a] >= out["attractor_lim"][i, a]


def test_matching_by_strobe_set_distance():
    """Hausdorff distances and the greedy matching, against values worked out by hand."""
    assert rk.strobe_set_distance([[0.0, 0.0]], [[3.0, 4.0]]) == 5.0
    # {0, (1, 0)} against {(0.1, 0)}: farthest point of the first from the second is 0.9
    assert rk.strobe_set_distance([[0.0, 0.0], [1.0, 0.0]], [[0.1, 0.0], [np.nan, np.nan]]) == pytest.approx(0.9)
    # nearest pairs first: A(0)-a(0.5) at 0.5 is taken before B(1.2)-a at 0.7 and A-b(-0.6) at 0.6,
    # and B-b at 1.8 is beyond 1.0: b is born, B dies (a sum-optimal assignment, A-b + B-a = 1.3,
    # would have moved both)
    match, dist = rk.match_attractors([[[0.0, 0.0]], [[1.2, 0.0]]], [[[0.5, 0.0]], [[-0.6, 0.0]]], 1.0)
    assert match.tolist() == [0, -1] and dist[0] == pytest.approx(0.5) and np.isnan(dist[1])
    prev = [[[0.0, 0.0]], [[0.3, 0.0]]]
    cur = [[[0.1, 0.0]], [[2.0, 0.0]]]
    ids, _, n = rk.follow_attractors([prev, cur, [[[2.05, 0.0]]]], 0.25)
    # value 0: ids 0, 1; value 1: 0 kept, the far one born (2), 1 dies; value 2: 2 kept, 0 dies
    assert [i.tolist() for i in ids] == [[0, 1], [0, 2], [2]] and n == 3
    with pytest.raises(ValueError, match="max_distance"):
        rk.match_attractors(prev, cur, -1.0)


@pytest.mark.parametrize("change, field", [
    ({"options": {"x0_min": 1.0, "x0_max": 0.0}}, ("options", "x0_max")),
    ({"options": {"initial_conditions": "sobol"}}, ("options", "initial_conditions")),
    ({"options": {"match_distance": 0.0}}, ("options", "match_distance")),
    ({"options": {"ic_x0_num": 1000, "ic_v0_num": 1000}}, ("options", "ic_v0_num")),
    ({"params": {**WELLS, "x0": 0.5}}, ("params", "x0")),
    ({"axes": {"x0": {"values": [0.5]}}}, ("axes", "x0")),
])
def test_bad_input_names_the_field(change, field):
    with pytest.raises(rk.InputError) as err:
        ScanSpec.parse("attractors", {**REQUEST, **change})
    assert err.value.loc == field


def test_a_service_limit_counts_trajectories():
    """A service's points limit counts every initial condition at every value (7 x 64 = 448)."""
    from worker.spec import LimitExceeded

    assert ScanSpec.parse("attractors", REQUEST, max_points=448).n_points == 7
    with pytest.raises(LimitExceeded) as err:
        ScanSpec.parse("attractors", REQUEST, max_points=447)
    assert err.value.loc == ("options", "ic_v0_num") and "448 trajectories" in str(err.value)


def test_through_a_live_server(live_server, direct):
    """The same request through a server: the same numbers over HTTP, its plot, its findings."""
    from conftest import run_job
    from worker.registry import KINDS

    spec, (_, chunks, out) = direct
    r = httpx.post(f"{live_server}/processes/attractors/execution",
                   json={"inputs": {**REQUEST, "options": {**REQUEST["options"], "v0_max": -2.0}}})
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == "inputs.options.v0_max", r.text
    job = run_job(live_server, "attractors", REQUEST)
    info = httpx.get(f"{live_server}/jobs/{job}").json()
    the_plan = plan(spec)
    assert the_plan.n_tasks == the_plan.n_chunks + 1 == 3  # a task per block of values, then the reduce
    assert info["chunksDone"] == info["chunks"] == the_plan.n_tasks
    ds = xr.open_zarr(f"{live_server}/jobs/{job}/zarr", consolidated=True, mask_and_scale=False)
    assert ds.attrs["kind"] == "attractors" and ds.attrs["parameter"] == "F" and ds.attrs["initial_conditions"] == 64
    assert ds["attractor_fraction"].dims == ("F", "attractor_id") and ds["attractor_x"].dims == ("F", "attractor_id", "attractor_point")
    for name, value in {**chunks, **out}.items():
        np.testing.assert_array_equal(ds[name].values, value, err_msg=name)
    png = httpx.get(f"{live_server}/jobs/{job}/plot.png", timeout=60)
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    text, _ = KINDS["attractors"].findings(xr.open_zarr(f"{live_server}/jobs/{job}/zarr", consolidated=True).load())
    assert text.startswith("4 attractors followed along F from 64 initial conditions.")
    assert text.count("dies between 0.122 and 0.128") == 2 and text.count("born between 0.104 and 0.11;") == 2


def test_random_initial_conditions_find_the_same_attractors(direct):
    """Seeded random initial conditions (100 in the same box) reach the attractors the grid finds,
    at a value with four and one with two, within the cycle cells' side; the same seed draws the
    same points."""
    from worker.kinds.attractors import initial_conditions

    _, (_, _, grid_out) = direct
    request = {**REQUEST, "axes": {"F": {"values": [F_VALUES[3], F_VALUES[5]]}},
               "options": {**REQUEST["options"], "initial_conditions": "random", "ic_points": 100, "ic_seed": 7}}
    spec = ScanSpec.parse("attractors", request)
    x0, v0 = initial_conditions(spec.options)
    assert x0.size == 100 and np.all((-1.5 <= x0) & (x0 <= 1.5) & (-1.5 <= v0) & (v0 <= 1.5))
    assert np.array_equal(initial_conditions(spec.options)[0], x0)
    _, chunks, out = compute(spec, None)
    assert chunks["attractors_found"].tolist() == [4, 2]
    for i, g in ((0, 3), (1, 5)):
        mine = sorted(np.round(out["attractor_x"][i, np.nan_to_num(out["attractor_fraction"][i]) > 0, 0], 6).tolist())
        theirs = sorted(np.round(grid_out["attractor_x"][g, np.nan_to_num(grid_out["attractor_fraction"][g]) > 0, 0], 6).tolist())
        np.testing.assert_allclose(mine, theirs, atol=spec.scan_options.cycle_tol)


FIG1 = {"gamma": -1.0, "alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.5, "eps": 1.0, "lambda": 1.0,
        "Omega": 1.0}


def _fig1_rhs(F):
    def rhs(t, y):
        x, v = y[0], y[1]
        return [v, F * math.cos(t) - 0.5 * (1 - v * v) * v - 0.5 * v * v - 0.5 * v * x - 0.5 * v * v * x + x - x ** 3]
    return rhs


def test_an_attractor_keeps_its_id_through_period_doublings():
    """The paper's Fig. 1 set with gamma = -1 (the right well's orbit from F = 0 doubles at F =
    0.4540826 and 0.4647439: the continuation engine's cascade, tests/test_continuation_cascade.py):
    the kind follows one attractor through both doublings, its period 1, 1, 2, 2, 4 changing
    between the values bracketing each doubling. Each period is confirmed by DOP853 from the
    kind's strobe point: back within 1e-5 after p periods, not after p/2."""
    from rayduff_kernels.continuation import follow_period_doublings

    cascade = follow_period_doublings(seed_from_state({**FIG1, "F": 0.0}, 1.0, 0.0), "F", (0.0, 1.0), 2)
    pd1, pd2 = (p.value for p in cascade.points)
    values = [0.445, 0.450, 0.456, 0.460, 0.466]
    assert values[1] < pd1 < values[2] and values[3] < pd2 < values[4]
    spec = ScanSpec.parse("attractors", {"params": FIG1, "axes": {"F": {"values": values}},
                                         "options": {"ic_x0_num": 8, "ic_v0_num": 8}})
    _, chunks, out = compute(spec, None)
    assert int(out["attractors_followed"]) == 1 and chunks["attractors_found"].tolist() == [1] * 5
    assert out["attractor_period"][:, 0].tolist() == [1, 1, 2, 2, 4]
    assert out["first_value"][0] == values[0] and out["last_value"][0] == values[-1]
    assert np.all(out["attractor_moved"][1:, 0] < spec.options["match_distance"])
    for i, F in enumerate(values):
        p = int(out["attractor_period"][i, 0])
        z = np.array([out["attractor_x"][i, 0, 0], out["attractor_v"][i, 0, 0]])
        T1 = 2 * math.pi
        s = solve_ivp(_fig1_rhs(F), (0, p * T1), z, method="DOP853", rtol=1e-11, atol=1e-12,
                      t_eval=[p * T1 / 2, p * T1])
        assert np.abs(s.y[:, -1] - z).max() < 1e-5, (F, p)
        if p > 1:
            assert np.abs(s.y[:, 0] - z).max() > 1e-3, (F, p)


def test_a_tip_is_reported_only_where_the_leader_is_significant():
    """The largest basin passes from one attractor to another only where each leads by more than
    2 standard errors of the difference: at n = 100, 0.60 against 0.10 leads, 0.30 against 0.32
    does not (difference 0.02, its standard error 0.065), 0.10 against 0.70 does."""
    from worker.kinds.attractors import _tips

    f = np.array([[0.60, 0.10], [0.30, 0.32], [0.10, 0.70]])
    se = np.sqrt(f * (1 - f) / 100)
    ds = xr.Dataset({"attractor_fraction": (("F", "attractor_id"), f), "attractor_fraction_stderr": (("F", "attractor_id"), se)},
                    coords={"F": [0.1, 0.2, 0.3]})
    assert _tips(ds, "F", 2) == ["from attractor 0 to 1 between 0.1 and 0.3"]
    assert _tips(ds.isel(F=[0, 1]), "F", 2) == []


def test_the_tipping_matrix_sends_the_dying_attractors_basin_to_the_survivors(direct, folds):
    """Between the values bracketing the small orbits' fold (F = 0.1237: tests/test_attractors_kind's
    folds, by continuation), each dying attractor's row of the tipping matrix, counted again here
    from the stored ids: its whole basin goes elsewhere, none stays, and the rows sum to 1."""
    spec, (_, _, out) = direct
    F = np.asarray(F_VALUES)
    death, _ = folds
    k = int(np.searchsorted(F, death.value)) - 1  # F[k] < fold < F[k + 1]
    M = spec.options["max_attractors"]
    tip, se = out["tipping"], out["tipping_stderr"]
    assert tip.shape == (len(F), M, M + 3) and np.isnan(tip[-1]).all()
    ids = out["attractor"]
    dying = [a for a in range(int(out["attractors_followed"])) if out["last_value"][a] == F[k]]
    assert len(dying) == 2  # the small orbit of each well
    for a in dying:
        mine = ids[k] == a
        n_a = int(mine.sum())
        for b in range(M):
            count = int((ids[k + 1][mine] == b).sum())
            assert tip[k, a, b] == pytest.approx(count / n_a)
            assert se[k, a, b] == pytest.approx(math.sqrt(count / n_a * (1 - count / n_a) / n_a))
        for j, code in enumerate((rk.ESCAPED_ID, rk.UNSETTLED_ID, -3)):
            assert tip[k, a, M + j] == pytest.approx(np.mean(ids[k + 1][mine] == code))
        assert tip[k, a, a] == 0.0  # it is gone at F[k + 1]
        survivors = [b for b in range(M) if np.nan_to_num(out["attractor_fraction"][k + 1, b]) > 0]
        assert tip[k, a, survivors].sum() == pytest.approx(1.0 - tip[k, a, M:].sum())
        assert tip[k, a, survivors].sum() > 0.5  # most of it falls onto the surviving orbits
    present = ~np.isnan(tip[:-1, :, 0])
    np.testing.assert_allclose(tip[:-1][present].sum(axis=-1), 1.0, atol=1e-12)


def test_an_attractor_missed_at_one_value_keeps_its_id_when_found_again(direct):
    """Each value's catalogue with one attractor deleted at the middle value (as if its basin
    there were smaller than the initial conditions' spacing): followed, it keeps its id at the
    next value instead of being born again; Newton shooting continued from its orbit at the
    value before (the continuation engine, another method) lands on its strobe point there."""
    spec, (_, chunks, out) = direct
    i = 3
    a = next(b for b in range(int(out["attractors_followed"]))
             if all(np.nan_to_num(out["attractor_fraction"][j, b]) > 0 for j in (i - 1, i, i + 1))
             and out["attractor_period"][i, b] == 1)
    cand = {k: np.array(v, copy=True) for k, v in chunks.items() if k.startswith("candidate_")}
    slot = int(np.argmin([rk.strobe_set_distance(np.stack([cand["candidate_x"][i, j], cand["candidate_v"][i, j]], -1),
                                                 np.stack([out["attractor_x"][i, a], out["attractor_v"][i, a]], -1))
                          if cand["candidate_count"][i, j] > 0 else np.inf for j in range(cand["candidate_count"].shape[1])]))
    cand["candidate_count"][i, slot] = 0
    cand["candidate_id"][i][cand["candidate_id"][i] == slot] = -3
    missed = follow(cand, spec.axes["F"], spec.options["max_attractors"], spec.options["match_distance"],
                    ic_grid(spec.options))
    assert int(missed["attractors_followed"]) == int(out["attractors_followed"])  # none born again
    np.testing.assert_array_equal(missed["attractor"][i + 1], out["attractor"][i + 1])
    assert missed["attractor_fraction"][i, a] == 0.0 and missed["attractor_fraction"][i + 1, a] > 0
    # Newton: the orbit at F[i - 1], continued to F[i + 1], is the one found again
    F = spec.axes["F"]
    seed = seed_from_state({**WELLS, "F": float(F[i - 1])}, float(out["attractor_x"][i - 1, a, 0]),
                           float(out["attractor_v"][i - 1, a, 0]))
    branch = continue_orbit(seed, "F", (float(F[i - 1]), float(F[i + 1]) + 0.01), values=[float(F[i + 1])])
    at = [p for p in branch.values_found if p.value == pytest.approx(float(F[i + 1]))]
    assert at, branch.stop_reason
    found = np.array([missed["attractor_x"][i + 1, a, 0], missed["attractor_v"][i + 1, a, 0]])
    assert np.abs(np.array([at[0].x, at[0].v]) - found).max() < 1e-4


def test_twins_flag_the_sensitive_initial_conditions_and_give_robust_fractions(direct):
    """At each value the kind's sensitive flags are rayduff_kernels.final_state_sensitivity's over
    the same initial conditions and options (one block, the kernels' own path); the robust
    fractions are counts over the initial conditions not flagged, redone here from the stored ids."""
    spec, (_, chunks, out) = direct
    x0, v0 = ic_grid(spec.options)
    X0, V0 = np.meshgrid(x0, v0, indexing="ij")
    for i, F in enumerate(F_VALUES):
        ref = rk.final_state_sensitivity({**WELLS, "F": F, "x0": X0.ravel(), "v0": V0.ravel()}, spec.scan_options)
        np.testing.assert_array_equal(chunks["sensitive"][i], ref["sensitive"], err_msg=str(F))
        flagged = chunks["sensitive"][i] == 1
        assert out["sensitive_fraction"][i] == pytest.approx(flagged.mean())
        robust = out["attractor"][i][~flagged]
        for a in range(int(out["attractors_followed"])):
            f = np.mean(robust == a)
            assert out["attractor_fraction_robust"][i, a] == pytest.approx(f)
            assert out["attractor_fraction_robust_stderr"][i, a] == pytest.approx(math.sqrt(f * (1 - f) / robust.size))
    assert np.any(chunks["sensitive"] == 1) or np.all(chunks["sensitive"] == 0)
    off = ScanSpec.parse("attractors", {**REQUEST, "options": {**REQUEST["options"], "sensitivity": False}})
    _, chunks_off, out_off = compute(off, None)
    assert np.all(chunks_off["sensitive"] == -1) and np.isnan(out_off["attractor_fraction_robust"]).all()
    np.testing.assert_array_equal(out_off["attractor"], out["attractor"])  # the points do not depend on their twins
