"""Template, region writes, chunk records and dismissal, in process (no cluster)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk
from worker import tasks
from worker.planning import plan
from worker.spec import ScanSpec
from worker.store import JobStore, valid_store_key
from worker.template import build_template, estimate_bytes

JOB = "0123456789abcdef0123456789abcdef"
INPUTS = {"axes": {"F": {"start": 0, "stop": 2, "num": 5}, "alpha": {"values": [0.1, 0.3]}},
          "options": {"transient_periods": 5, "periods": 10, "samples": 3, "chunk_points": 3, "warmup_periods": 0}}


def open_store(store, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(store.zarr_store(read_only=True), **kw).load()


@pytest.mark.parametrize("fraction", [0.1, 0.5])
def test_template_then_chunks_equal_direct(tmp_path, fraction):
    inputs = {**INPUTS, "options": {**INPUTS["options"], "check_fraction": fraction}}
    spec = ScanSpec.parse("bifurcation", inputs)
    store = JobStore(str(tmp_path), JOB)
    store.write_template(build_template(spec, JOB))
    assert store.has_template() and not store.chunk_records()
    the_plan = plan(spec)
    checked = int(rk.check_selection({"F": np.linspace(0, 2, 5)[:, None], "alpha": np.array([0.1, 0.3])},
                                     spec.scan_options).sum())
    assert sum(len(c) for c in the_plan.checks) == checked
    # check tasks first (the service's dask dependencies order them so), then the chunks
    order = [*range(the_plan.n_chunks, the_plan.n_tasks), *range(the_plan.n_chunks)]
    for i in order:
        rec = tasks.run_chunk({"root": str(tmp_path), "job_id": JOB, "spec": spec.dumps(), "chunk": i})
        assert rec["status"] == "done" and rec["chunk"] == i
    # a second run of a done chunk computes nothing
    again = tasks.run_chunk({"root": str(tmp_path), "job_id": JOB, "spec": spec.dumps(), "chunk": 0})
    assert again["status"] == "skipped"
    assert {c: len(r) for c, r in store.chunk_records().items()} == {i: 1 for i in range(the_plan.n_tasks)}
    ds = open_store(store)
    F, alpha = np.meshgrid(np.linspace(0, 2, 5), [0.1, 0.3], indexing="ij")
    direct = rk.simulate({"F": F, "alpha": alpha}, spec.scan_options, tangents=1)
    for name in ("x", "v", "lle", "regime", "period", "escape_time", "resolved"):
        np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)
    raw = open_store(store, mask_and_scale=False)  # as stored: int8 regime, not decoded to float
    assert estimate_bytes(spec) == sum(v.nbytes for v in raw.data_vars.values())


def test_dismissed_job_writes_nothing(tmp_path):
    spec = ScanSpec.parse("lyapunov", INPUTS | {"options": {"chunk_points": 10}})
    store = JobStore(str(tmp_path), JOB)
    store.write_template(build_template(spec, JOB))
    store.dismiss()
    rec = tasks.run_chunk({"root": str(tmp_path), "job_id": JOB, "spec": spec.dumps(), "chunk": 0})
    assert rec["status"] == "dismissed"
    assert not (tmp_path / JOB / "result.zarr").exists() and not store.chunk_records()


def test_stops_at_block_boundary(tmp_path, monkeypatch):
    from worker.kind_support import simulation

    n = 4 * simulation.SUBBLOCK_POINTS
    spec = ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": n}},
                                       "options": {"chunk_points": n, "transient_periods": 1, "periods": 2,
                                                   "warmup_periods": 0}})
    calls = []
    monkeypatch.setattr(tasks, "STOP_CHECK_SECONDS", 0.0)
    real = rk.simulate

    def counting(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            JobStore(str(tmp_path), JOB).dismiss()
        return real(*a, **k)

    monkeypatch.setattr(rk, "simulate", counting)
    store = JobStore(str(tmp_path), JOB)
    store.write_template(build_template(spec, JOB))
    rec = tasks.run_chunk({"root": str(tmp_path), "job_id": JOB, "spec": spec.dumps(), "chunk": 0})
    assert rec["status"] == "dismissed", (rec, len(calls))
    assert len(calls) == 2  # of 4 sub-blocks: stopped at the boundary after the dismissal
    assert not store.chunk_records()


def test_sub_blocks_are_whole_step_counts():
    """Each kernel call holds points of one step count, at most SUBBLOCK_POINTS, in their order;
    a step count's points are cut into as few calls as that allows, of about equal length."""
    from worker.kind_support.simulation import SUBBLOCK_POINTS, sub_blocks

    most = SUBBLOCK_POINTS
    steps = np.random.default_rng(3).permutation(np.repeat([256, 320, 384], [most + 76, 100, 2 * most]))
    calls = sub_blocks(steps)
    assert sorted(np.concatenate(calls).tolist()) == list(range(steps.size))
    assert all(np.unique(steps[c]).size == 1 and c.size <= most and np.all(np.diff(c) > 0) for c in calls)
    sizes = {int(steps[c[0]]): [] for c in calls}
    for c in calls:
        sizes[int(steps[c[0]])].append(c.size)
    assert sizes == {256: [most // 2 + 64, most // 2 + 12], 320: [100], 384: [most, most]}


def test_chunk_runs_one_kernel_call_per_step_count(tmp_path, monkeypatch):
    """A chunk of an F x Omega map calls the kernels once per step count it holds (each call's
    drain costs work however few points it has: worker.kind_support.simulation.SUBBLOCK_POINTS)."""
    spec = ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 384},
                                                "Omega": {"start": 0.8, "stop": 1.4, "num": 2}},
                                       "options": {"chunk_points": 768, "transient_periods": 1, "periods": 2,
                                                   "warmup_periods": 0, "check": "none"}})
    assert plan(spec).n_chunks == 1
    steps = []
    real = rk.simulate

    def counting(params, *a, **k):
        steps.append(np.unique(rk.steps_per_period(np.asarray(params["Omega"]), spec.scan_options)).tolist())
        return real(params, *a, **k)

    monkeypatch.setattr(rk, "simulate", counting)
    store = JobStore(str(tmp_path), JOB)
    store.write_template(build_template(spec, JOB))
    rec = tasks.run_chunk({"root": str(tmp_path), "job_id": JOB, "spec": spec.dumps(), "chunk": 0})
    assert rec["status"] == "done"
    assert len(steps) == 2 and all(len(s) == 1 for s in steps) and steps[0] != steps[1], steps


@pytest.mark.parametrize("key, ok", [("zarr.json", True), ("lle/c/0/1", True), ("../x", False), ("a/../b", False),
                                     ("/etc/passwd", False), ("", False), ("a\\b", False), ("a//b", False), (".", False)])
def test_valid_store_key(key, ok):
    assert valid_store_key(key) is ok


# ------------------------------------------------------------------ a store still being computed
def test_reserved_fill_values_are_never_a_code():
    """Every integer dtype the kinds store has a fill value no regime, flag or period takes."""
    from rayduff_kernels.types import FILL_VALUES, MAX_PERIOD, REGIME_FLAGS, RESOLVED_FLAGS, Regime, fill_value
    from worker.registry import KINDS

    assert np.isnan(fill_value("float64"))
    assert fill_value("int8") not in {int(r) for r in Regime} | set(RESOLVED_FLAGS["flag_values"]) | {0, 1}
    assert fill_value("int8") not in REGIME_FLAGS["flag_values"]
    # periods are 0..max_period, and max_period's bound is MAX_PERIOD, inside int16 above its fill
    assert rk.ScanOptions.describe()["max_period"]["maximum"] == MAX_PERIOD
    assert fill_value("int16") < 0 < MAX_PERIOD < np.iinfo(np.int16).max
    with pytest.raises(ValueError, match="dtype: bool"):
        fill_value("bool")
    seeds = {"parameter": "F", "range": [0.0, 1.0], "seeds": [{"from": "state", "x": 0.0, "v": 0.0, "value": 0.0}]}
    examples = {"basin": {}, "continuation": seeds,
                "bifurcation_curve": {**seeds, "bifurcation": "fold", "second_parameter": "Omega",
                                      "second_range": [0.5, 1.5]}}
    for kind in KINDS.values():
        spec = ScanSpec.parse(kind.name, examples.get(kind.name, {"axes": {"F": {"values": [0.5]}}}))
        names = {v.name for v in kind.variables(spec)}
        assert kind.marker in names, kind.name
        for var in kind.variables(spec):
            assert np.dtype(var.dtype).name in FILL_VALUES, (kind.name, var.name, var.dtype)  # no bools
            flags = var.attrs.get("flag_values")
            if flags is not None:
                assert fill_value(var.dtype) not in flags, (kind.name, var.name)


def _direct_amplitude(spec, alpha):
    import warnings as _w

    omega = spec.axes["Omega"]
    params = {**spec.params, "alpha": alpha}
    o = spec.options
    with _w.catch_warnings():
        _w.simplefilter("ignore")
        hb = rk.harmonic_balance(params, "Omega", omega, max_branches=o["max_branches"],
                                 steps_per_period=o["hb_steps_per_period"])
    sw = rk.amplitude_sweep(params, "Omega", omega, spec.scan_options,
                            transient_periods=o["sweep_transient_periods"], average_periods=o["sweep_average_periods"])
    return hb, sw


@pytest.mark.parametrize("kind", ["lyapunov", "amplitude"])
def test_running_store_reads_missing_until_finished(tmp_path, kind):
    """A store with some chunks written: each point of a chunk not written reads missing (NaN)
    in every variable, none as a regime or flag; the written ones equal the kernels; the
    attributes say running until mark_finished, then successful (consolidated metadata too)."""
    from rayduff_kernels.types import fill_value

    if kind == "lyapunov":
        inputs = {"axes": {"F": {"start": 0, "stop": 2, "num": 5}, "alpha": {"values": [0.1, 0.3]}},
                  "options": {"transient_periods": 5, "periods": 10, "chunk_points": 4, "warmup_periods": 0,
                              "check": "none"}}
    else:
        inputs = {"params": {"F": 0.5}, "axes": {"Omega": {"start": 0.6, "stop": 1.6, "num": 5},
                                                 "alpha": {"values": [0.1, 0.3]}},
                  "options": {"hb_steps_per_period": 64, "sweep_transient_periods": 20, "sweep_average_periods": 10,
                              "chunk_points": 5}}
    spec = ScanSpec.parse(kind, inputs)
    store = JobStore(str(tmp_path), JOB)
    store.write_template(build_template(spec, JOB))
    the_plan = plan(spec)
    assert the_plan.n_chunks >= 2 and the_plan.n_tasks == the_plan.n_chunks
    done = [0]  # chunk 0 only
    for i in done:
        assert tasks.run_chunk({"root": str(tmp_path), "job_id": JOB, "spec": spec.dumps(), "chunk": i})["status"] == "done"
    ds = open_store(store)
    raw = open_store(store, mask_and_scale=False)
    assert ds.attrs["job_status"] == "running"
    written = np.zeros(tuple(ds.sizes[d] for d in the_plan.dims), bool)
    for i in done:
        written[tuple(the_plan.block(i)[d] for d in the_plan.dims)] = True
    assert written.any() and not written.all()
    group = store.open_group("r")
    for name, var in ds.data_vars.items():
        stored = np.dtype(raw[name].dtype)
        assert stored.kind in "fi", (name, stored)  # no bools: they could not be missing
        fill = fill_value(stored)
        zfill = group[name].fill_value
        assert (np.isnan(zfill) and np.isnan(fill)) if stored.kind == "f" else int(zfill) == fill, name
        grid = np.broadcast_to(written.reshape(written.shape + (1,) * (var.ndim - written.ndim)), var.shape)
        assert np.isnan(var.values[~grid]).all(), name  # missing, never a code
        if stored.kind == "i":
            assert (raw[name].values[~grid] == fill).all(), name
            assert not np.isin(raw[name].values[grid], [fill]).any(), name
    # what was computed equals the kernels, whatever the fill around it
    if kind == "lyapunov":
        F, alpha = np.meshgrid(np.linspace(0, 2, 5), [0.1, 0.3], indexing="ij")
        direct = rk.simulate({"F": F, "alpha": alpha}, spec.scan_options, tangents=2)
        for name in ("lle", "lle2", "regime", "period", "escape_time", "resolved"):
            np.testing.assert_array_equal(ds[name].values[written], direct[name][written], err_msg=name)
    else:
        hb, sw = _direct_amplitude(spec, 0.1)
        for name in ("A", "stable", "shooting_converged"):
            np.testing.assert_array_equal(ds[name].isel(alpha=0).values, hb[name], err_msg=name)
        for key in ("up_escaped", "down_escaped", "up_A"):
            np.testing.assert_array_equal(ds[f"sweep_{key}"].isel(alpha=0).values, sw[key], err_msg=key)
        assert list(ds.stable.attrs["flag_values"]) == [0, 1] and ds.stable.attrs["flag_meanings"] == "unstable stable"
    for i in range(the_plan.n_chunks):
        tasks.run_chunk({"root": str(tmp_path), "job_id": JOB, "spec": spec.dumps(), "chunk": i})
    assert open_store(store).attrs["job_status"] == "running"  # chunks never change the attributes
    store.mark_finished("successful")
    for consolidated in (True, False):
        again = open_store(store, consolidated=consolidated)
        assert again.attrs["job_status"] == "successful" and again.attrs["job_finished"], consolidated
        assert "job ended successful" in again.attrs["history"].splitlines()[-1]
        assert set(again.data_vars) == set(ds.data_vars)
        marker = again[spec.kind_obj.marker].values
        assert not np.isnan(marker).any()


def test_marker_is_written_after_every_other_variable(tmp_path, monkeypatch):
    """The kind's marker variable's chunk is put only once every other variable's chunk is."""
    from zarr.storage import LocalStore

    puts: list[str] = []

    class Recording(LocalStore):
        async def set(self, key, value, *a, **k):
            await super().set(key, value, *a, **k)
            puts.append(key)

    spec = ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 4}},
                                       "options": {"transient_periods": 2, "periods": 4, "check": "none",
                                                   "warmup_periods": 0, "duration": "fixed"}})
    store = JobStore(str(tmp_path), JOB)
    store.write_template(build_template(spec, JOB))
    monkeypatch.setattr(JobStore, "zarr_store", lambda self, read_only=False: Recording(self.result_path,
                                                                                        read_only=read_only))
    tasks.run_chunk({"root": str(tmp_path), "job_id": JOB, "spec": spec.dumps(), "chunk": 0})
    chunks = [k for k in puts if "/c/" in k]
    names = [k.split("/c/")[0] for k in chunks]
    # escape_time is NaN everywhere (every orbit bounded): equal to its fill value, a chunk zarr
    # does not write (write_empty_chunks=False), and reads the same
    assert np.isnan(open_store(store)["escape_time"].values).all()
    assert sorted(names) == sorted(v.name for v in spec.kind_obj.variables(spec) if v.name != "escape_time"), puts
    assert names[-1] == spec.kind_obj.marker == "regime"
