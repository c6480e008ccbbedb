"""The continuation and bifurcation_curve kinds end to end through a live server (issue 16, items 4 and 5).

Every reference is computed here, with the engine called directly
(:mod:`rayduff_kernels.continuation`): the branch the service computes from a seed must be the
one the engine computes from the same seed (the same code on the same machine: bit for bit),
and a codim-2 fold curve's F at three values of Omega must be the fold that one-parameter
continuation in F finds at that Omega. Bad seeds are refused at submission with a 4xx naming
the field; several seeds run as several dask tasks; overlays are drawn and refused.

Parameters: the paper's Fig. 1 (eps = 1, alpha = 0, beta = k1 = k2 = mu = 0.5, lambda = 1,
Omega = 1), gamma = -1 (the x ~ +1 well) unless said otherwise.
"""

from __future__ import annotations

import argparse
import json

import httpx
import numpy as np
import pytest
import xarray as xr

from conftest import run_job, submit, wait_job
from rayduff_kernels.continuation import (continue_orbit, seed_from_harmonic_balance, seed_from_samples,
                                          seed_from_state)
from test_plots import check_png

FIG1 = dict(alpha=0.0, beta=0.5, k1=0.5, k2=0.5, mu=0.5, eps=1.0, Omega=1.0, **{"lambda": 1.0})
WELL = {**FIG1, "gamma": -1.0}
#: bifurcations relocated at half the step, no per-point check: the tests' runs stay short
FAST = {"check": "bifurcations"}


def open_ds(url: str, job: str) -> xr.Dataset:
    return xr.open_zarr(f"{url}/jobs/{job}/zarr", consolidated=True).load()


def post(url: str, kind: str, inputs: dict) -> httpx.Response:
    return httpx.post(f"{url}/processes/{kind}/execution", json={"inputs": inputs}, timeout=60)


def bifurcations_of(ds: xr.Dataset, b: int) -> list[tuple[str, float]]:
    meanings = ds["bifurcation_kind"].attrs["flag_meanings"].split()
    n = int(ds["bifurcations_found"].values[b])
    kinds = ds["bifurcation_kind"].values[b, :n]
    return [(meanings[int(k)], float(v)) for k, v in zip(kinds, ds["bifurcation_value"].values[b, :n])]


@pytest.mark.timeout(300)
def test_branch_from_a_harmonic_balance_seed_is_the_engines(live_server):
    """HB solution 2 at F = 0 (the x = +1 equilibrium) followed in F: its period doublings and
    fold (F = 0.454083, 0.964237, 0.964575) are the engine's own, bit for bit; the dataset is
    along arclength with CF attributes, padded with missing values beyond the branch."""
    job = run_job(live_server, "continuation", {
        "params": WELL, "parameter": "F", "range": [0.0, 2.0], "options": FAST,
        "seeds": [{"from": "harmonic_balance", "solution": 2, "value": 0.0}], "values": [0.3]})
    ds = open_ds(live_server, job)
    ref = continue_orbit(seed_from_harmonic_balance({**WELL, "F": 0.0}, 2, FAST), "F", (0.0, 2.0), options=FAST,
                         values=[0.3])
    n = int(ds["points"].values[0])
    assert n == len(ref)
    np.testing.assert_array_equal(ds["F"].values[0, :n], ref.values)
    np.testing.assert_array_equal(ds["amplitude"].values[0, :n], ref.amplitude)
    np.testing.assert_array_equal(ds["stable"].values[0, :n] == 1, ref.stable)
    assert np.isnan(ds["F"].values[0, n:]).all() and np.isnan(ds["stable"].values[0, n:]).all()  # padding: missing
    found = bifurcations_of(ds, 0)
    assert found == [(b.kind, b.value) for b in ref.bifurcations]
    assert [(k, round(v, 6)) for k, v in found] == [("period_doubling", 0.454083), ("period_doubling", 0.964237),
                                                    ("fold", 0.964575)]
    tol = ds["bifurcation_tolerance"].values[0, :3]
    assert np.all(tol == ref.bifurcations[0].tolerance)
    np.testing.assert_array_equal(ds["bifurcation_multiplier_real"].values[0, :3],
                                  [b.multipliers.real for b in ref.bifurcations])
    assert ds["located_F"].values[0, 0] == 0.3 and ds["located_x"].values[0, 0] == ref.values_found[0].x
    assert ds.attrs["Conventions"] == "CF-1.10" and ds.attrs["parameter"] == "F" and "F" not in ds.attrs
    assert ds["bifurcation_kind"].attrs["flag_meanings"] == "fold branch_point period_doubling neimark_sacker"
    assert ds["stop_reason"].attrs["flag_meanings"].split()[int(ds["stop_reason"].values[0])] == ref.stop_reason
    png = httpx.get(f"{live_server}/jobs/{job}/plot.png", timeout=120)
    assert png.status_code == 200
    check_png(png.content)


@pytest.mark.timeout(300)
def test_several_seeds_are_several_parallel_tasks(live_server, live_server_process):
    """Four seeds (a family: gamma = -1 and +1, two wells): four tasks of one branch each, run
    by both workers; each branch the engine's from its own seed."""
    seeds = [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0},
             {"from": "state", "x": -1.0, "v": 0.0, "value": 0.0},
             {"from": "state", "x": 0.0, "v": 0.0, "value": 0.0, "params": {"gamma": 1.0}},
             {"from": "harmonic_balance", "solution": 0, "value": 0.2, "params": {"gamma": 1.0}}]
    job = run_job(live_server, "continuation", {"params": WELL, "parameter": "F", "range": [0.0, 2.0],
                                                 "options": FAST, "seeds": seeds})
    info = httpx.get(f"{live_server}/jobs/{job}").json()
    assert info["chunks"] == 4 == info["chunksDone"]
    records = [json.loads(p.read_text()) for p in (live_server_process.data_dir / "jobs" / job / "chunks").glob("*/*.json")]
    assert sorted(r["chunk"] for r in records) == [0, 1, 2, 3] and all(r["points"] == 1 for r in records)
    assert len({r["worker"] for r in records}) == 2, records  # the branches ran side by side on both workers
    ds = open_ds(live_server, job)
    assert list(ds["gamma"].values) == [-1.0, -1.0, 1.0, 1.0]
    for b, seed in enumerate(seeds):
        P = {**WELL, **seed.get("params", {}), "F": seed["value"]}
        s = (seed_from_state(P, seed["x"], seed["v"], options=FAST) if seed["from"] == "state"
             else seed_from_harmonic_balance(P, seed["solution"], FAST))
        ref = continue_orbit(s, "F", (0.0, 2.0), options=FAST)
        assert bifurcations_of(ds, b) == [(p.kind, p.value) for p in ref.bifurcations]
        assert int(ds["points"].values[b]) == len(ref)
    assert bifurcations_of(ds, 2)[0][0] == "neimark_sacker" and round(bifurcations_of(ds, 2)[0][1], 6) == 0.4172


@pytest.mark.timeout(300)
def test_seed_from_a_finished_bifurcation_jobs_periodic_point(live_server):
    """A bifurcation scan from (1, 0) at F = 0.2, 0.3 (period 1) and 0.5 (escapes): its point 1
    seeds a branch; the worker read that job's store, so the branch is the engine's from the
    same samples. A point that escaped, one out of range, a trajectory job, an unknown or a
    dismissed job are refused at submission, naming the field."""
    scan = run_job(live_server, "bifurcation", {
        "params": {**WELL, "x0": 1.0, "v0": 0.0}, "axes": {"F": {"values": [0.2, 0.3, 0.5]}},
        "options": {"transient_periods": 200, "periods": 40, "samples": 20, "check": "none"}})
    src = open_ds(live_server, scan)
    assert list(src["regime"].values) == [1, 1, 0]
    job = run_job(live_server, "continuation", {"params": WELL, "parameter": "F", "range": [0.0, 2.0],
                                                 "options": FAST, "seeds": [{"from": "job", "job": scan, "point": 1}]})
    ds = open_ds(live_server, job)
    seed = seed_from_samples({**WELL, "F": 0.3}, src["x"].values[1], src["v"].values[1], 1, FAST)
    ref = continue_orbit(seed, "F", (0.0, 2.0), options=FAST)
    n = int(ds["points"].values[0])
    assert n == len(ref) and ds["F"].values[0, 0] == 0.3
    np.testing.assert_array_equal(ds["x"].values[0, :n], ref.x)
    assert bifurcations_of(ds, 0) == [(p.kind, p.value) for p in ref.bifurcations]
    assert int(ds["seed_source"].values[0]) == 2 and np.isnan(ds["seed_value"].values[0])

    # a lyapunov map's point seeds a branch too (its orbit re-run with the map's options: issue 22),
    # a trajectory job's does not: it has no regime and period per point
    traj = run_job(live_server, "trajectory", {"params": WELL, "axes": {"F": {"values": [0.2]}},
                                               "options": {"periods": 2, "points_per_period": 8}})
    gone = submit(live_server, "bifurcation", {"params": WELL, "axes": {"F": {"values": [0.25]}},
                                               "options": {"transient_periods": 10, "periods": 10, "fresh": True}})
    assert httpx.delete(f"{live_server}/jobs/{gone}").status_code == 200
    wait_job(live_server, gone)
    base = {"params": WELL, "parameter": "F", "range": [0.0, 2.0]}
    for seed, field, words in [
        ({"job": scan, "point": 2}, "point", "did not settle as periodic"),
        ({"job": scan, "point": 3}, "point", "has 3 points"),
        ({"job": traj, "point": 0}, "job", "without regime and period per point"),
        ({"job": "0" * 32, "point": 0}, "job", "no job"),
        ({"job": gone, "point": 0}, "job", "dismissed"),
        ({"job": scan, "point": 0, "params": {"mu": 0.25}}, "point", "mu"),
    ]:
        r = post(live_server, "continuation", {**base, "seeds": [{"from": "job", **seed}]})
        assert r.status_code == 422, r.text
        assert r.json()["field"] == f"inputs.seeds[0].{field}" and words in r.json()["detail"], r.text


@pytest.mark.timeout(120)
@pytest.mark.parametrize("change, field", [
    (lambda i: i.pop("seeds"), "inputs"),
    (lambda i: i.update(seeds=[]), "inputs.seeds"),
    (lambda i: i.update(seeds=[{"from": "nowhere"}]), "inputs.seeds[0].from"),
    (lambda i: i.update(seeds=[{"from": "state", "v": 0.0}]), "inputs.seeds[0]"),
    (lambda i: i.update(seeds=[{"from": "state", "x": "one", "v": 0.0}]), "inputs.seeds[0].x"),
    (lambda i: i.update(seeds=[{"from": "harmonic_balance", "solution": 7}]), "inputs.seeds[0].solution"),
    (lambda i: i.update(seeds=[{"from": "harmonic_balance", "value": 2.5}]), "inputs.seeds[0].value"),
    (lambda i: i.update(seeds=[{"from": "state", "x": 1, "v": 0, "period": 9}]), "inputs.seeds[0].period"),
    (lambda i: i.update(seeds=[{"from": "state", "x": 1, "v": 0, "params": {"x0": 1}}]),
     "inputs.seeds[0].params.x0"),
    (lambda i: i.update(seeds=[{"from": "state", "x": 1, "v": 0, "params": {"F": 1}}]), "inputs.seeds[0].params.F"),
    (lambda i: i.update(seeds=[{"from": "state", "x": 1, "v": 0, "direction": 0}]), "inputs.seeds[0].direction"),
    (lambda i: i.update(seeds=[{"from": "job", "job": "abc"}]), "inputs.seeds[0]"),
    (lambda i: i.update(range=[2.0, 0.0]), "inputs.range"),
    (lambda i: i.update(parameter="x0"), "inputs.parameter"),
    (lambda i: i.update(parameter="Omega", range=[0.0, 2.0]), "inputs.range[0]"),
    (lambda i: i.update(options={"ds_min": 0.5, "ds_max": 0.1}), "inputs.options.ds_min"),
    (lambda i: i.update(options={"newton_tol": 1.0}), "inputs.options.newton_tol"),
    (lambda i: i.update(axes={"F": {"values": [1.0]}}), "inputs.axes"),
])
def test_bad_seeds_and_settings_are_refused_naming_the_field(live_server, change, field):
    inputs = {"params": WELL, "parameter": "F", "range": [0.0, 2.0],
              "seeds": [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0}]}
    change(inputs)
    r = post(live_server, "continuation", inputs)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field, r.json()


@pytest.mark.timeout(120)
def test_the_kinds_describe_their_own_inputs(live_server):
    desc = httpx.get(f"{live_server}/processes/continuation").json()
    assert {"parameter", "range", "seeds", "values"} <= set(desc["inputs"])
    assert desc["inputs"]["seeds"]["minOccurs"] == 1
    assert desc["options"]["ds_max"]["default"] == 0.05  # the engine's own option, as it states it
    forms = desc["inputs"]["seeds"]["schema"]["items"]["oneOf"]
    assert sorted(f["properties"]["from"]["enum"][0] for f in forms) == ["harmonic_balance", "job", "state"]
    curve = httpx.get(f"{live_server}/processes/bifurcation_curve").json()
    assert {"bifurcation", "second_parameter", "second_range"} <= set(curve["inputs"])


@pytest.mark.timeout(300)
def test_codim2_fold_curve_through_the_service_matches_one_parameter_continuation(live_server):
    """The fold of the x ~ +1 branch followed in (F, Omega) by the service, its F located at
    Omega = 0.9, 1.02, 1.1 against the fold one-parameter continuation in F finds at each
    (the engine, here; both at 400 steps per period)."""
    opts = {"steps_per_period": 400, **FAST}
    checks = [0.9, 1.02, 1.1]
    job = run_job(live_server, "bifurcation_curve", {
        "params": WELL, "parameter": "F", "range": [0.0, 2.0], "bifurcation": "fold", "second_parameter": "Omega",
        "second_range": [0.85, 1.15], "values": checks, "options": opts,
        "seeds": [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0}]})
    ds = open_ds(live_server, job)
    meanings = ds["end_stop_reason"].attrs["flag_meanings"].split()
    assert [meanings[int(k)] for k in ds["end_stop_reason"].values[0]] == ["bound", "bound"]
    n = int(ds["points"].values[0])
    assert ds["Omega"].values[0, 0] == 0.85 and ds["Omega"].values[0, n - 1] == 1.15
    assert round(float(ds["start_F"].values[0]), 6) == 0.964575
    located = dict(zip(ds["located_Omega"].values[0], ds["located_F"].values[0]))
    for W in checks:
        seed = seed_from_state({**WELL, "F": 0.0, "Omega": W}, 1.0, 0.0, options=opts)
        one = continue_orbit(seed, "F", (0.0, 2.0), options=opts)
        # (at Omega = 0.9 the branch also folds twice near F = 0.44, a small S before the well's fold)
        folds = [b.value for b in one.bifurcations if b.kind == "fold" and b.value > 0.8]
        assert len(folds) == 1
        assert abs(located[W] - folds[0]) < 1e-10, (W, located[W], folds[0])
    png = httpx.get(f"{live_server}/jobs/{job}/plot.png", timeout=120)
    assert png.status_code == 200
    check_png(png.content)


@pytest.mark.timeout(400)
def test_overlays_are_drawn_and_refused(live_server, tmp_path, capsys):
    """A continuation job over an amplitude plot (its HB seeds' true orbits) and over a
    bifurcation diagram, a fold curve over a 2-D lyapunov map: PNGs, from the server and drawn
    here by `rayduff plot --overlay --local`; an unknown overlay is a 404, an unsuitable one a
    422, both naming overlay. The amplitude kind's findings with the overlay state where the
    true orbit and harmonic balance exist and are stable, in the engine's numbers."""
    F = {"start": 0.0, "stop": 1.2, "num": 7}
    amp = run_job(live_server, "amplitude", {"params": FIG1, "axes": {"F": F, "gamma": {"values": [-1.0, 1.0]}},
                                             "options": {"sweep": False, "hb_steps_per_period": 64}})
    seeds = [{"from": "harmonic_balance", "solution": 2, "value": 0.0, "params": {"gamma": -1.0}},
             {"from": "harmonic_balance", "solution": 0, "value": 0.0, "params": {"gamma": 1.0}}]
    cont = run_job(live_server, "continuation", {"params": FIG1, "parameter": "F", "range": [0.0, 1.2],
                                                  "options": FAST, "seeds": seeds})
    other = run_job(live_server, "continuation", {"params": {**WELL, "mu": 0.25}, "parameter": "F",
                                                   "range": [0.0, 1.2], "options": FAST, "seeds": seeds[:1]})
    bif = run_job(live_server, "bifurcation", {"params": {**WELL, "x0": 1.0, "v0": 0.0},
                                               "axes": {"F": {"values": [0.2, 0.4, 0.6]}},
                                               "options": {"transient_periods": 50, "periods": 20, "check": "none"}})
    plane = {k: v for k, v in WELL.items() if k != "Omega"}
    lyap = run_job(live_server, "lyapunov", {"params": plane, "axes": {"Omega": {"start": 0.85, "stop": 1.15, "num": 4},
                                                                       "F": {"start": 0.8, "stop": 1.1, "num": 4}},
                                             "options": {"transient_periods": 10, "periods": 10, "check": "none"}})
    curve = run_job(live_server, "bifurcation_curve", {
        "params": WELL, "parameter": "F", "range": [0.0, 2.0], "bifurcation": "fold", "second_parameter": "Omega",
        "second_range": [0.85, 1.15], "options": FAST, "seeds": [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0}]})
    for base, over in ((amp, cont), (bif, cont), (lyap, curve)):
        r = httpx.get(f"{live_server}/jobs/{base}/plot.png", params={"overlay": over}, timeout=120)
        assert r.status_code == 200, r.text
        check_png(r.content)
    for base, over, status in ((amp, "0" * 32, 404), (amp, "nope", 404), (amp, amp, 422), (amp, other, 422),
                               (lyap, cont, 422), (amp, curve, 422), (bif, curve, 422)):
        r = httpx.get(f"{live_server}/jobs/{base}/plot.png", params={"overlay": over}, timeout=120)
        assert r.status_code == status and r.json()["field"] == "overlay", (base, over, r.text)
    r = httpx.get(f"{live_server}/jobs/{amp}/plot.png", params={"overlay": other}, timeout=60)
    assert "mu = 0.25" in r.json()["detail"]

    from rayduff.commands import plot as plot_command

    p = argparse.ArgumentParser()
    plot_command.register(p.add_subparsers())
    out = tmp_path / "amp.png"
    args = p.parse_args(["plot", amp, "--overlay", cont, "--local", "-o", str(out), "--url", live_server])
    assert args.func(args) == 0
    check_png(out.read_bytes())
    args = p.parse_args(["plot", amp, "--overlay", curve, "-o", str(tmp_path / "bad.png"), "--url", live_server])
    assert args.func(args) != 0
    assert "overlay" in capsys.readouterr().err

    from worker.registry import get_kind

    text, differ = get_kind("amplitude").findings(open_ds(live_server, amp), open_ds(live_server, cont))
    ref = continue_orbit(seed_from_harmonic_balance({**WELL, "F": 0.0}, 2, FAST), "F", (0.0, 1.2), options=FAST)
    pd = next(b.value for b in ref.bifurcations if b.kind == "period_doubling")
    fold = next(b.value for b in ref.bifurcations if b.kind == "fold")
    assert f"{pd:.6f}" in text and f"{fold:.6g}" in text, text
    assert f"[0, {pd:.6g}]" in text, text  # stable from F = 0 to its first period doubling
    assert any("gamma = -1" in d and f"{pd:.6f}" in d for d in differ), differ
    assert any("gamma = 1" in d and "Neimark-Sacker" in d for d in differ), differ


@pytest.mark.timeout(180)
def test_the_command_line_submits_a_continuation(live_server, capsys):
    """`rayduff submit continuation -I NAME=JSON ...`: the kind's own inputs as JSON."""
    from rayduff.commands import submit as submit_command

    p = argparse.ArgumentParser()
    submit_command.register(p.add_subparsers())
    args = p.parse_args(["submit", "continuation", "gamma=-1", "mu=0.5", "beta=0.5", "k1=0.5", "k2=0.5", "alpha=0",
                         "Omega=1", "-I", 'parameter="F"', "-I", "range=[0, 0.6]", "-I",
                         'seeds=[{"from": "state", "x": 1, "v": 0, "value": 0}]', "-O", "check=bifurcations",
                         "--wait", "--url", live_server])
    assert args.func(args) == 0
    job = capsys.readouterr().out.strip().splitlines()[-1]
    ds = open_ds(live_server, job)
    assert [(k, round(v, 6)) for k, v in bifurcations_of(ds, 0)] == [("period_doubling", 0.454083)]
    args = p.parse_args(["submit", "continuation", "-I", "seeds=[{", "--url", live_server])
    assert args.func(args) == 2 and "--input seeds: not JSON" in capsys.readouterr().err
