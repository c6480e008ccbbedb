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


def open_store(store):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(store.zarr_store(read_only=True)).load()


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
    assert estimate_bytes(spec) == sum(v.nbytes for v in ds.data_vars.values())


def test_dismissed_job_writes_nothing(tmp_path):
    spec = ScanSpec.parse("lyapunov", INPUTS | {"options": {"chunk_points": 10}})
    store = JobStore(str(tmp_path), JOB)
    store.write_template(build_template(spec, JOB))
    store.dismiss()
    rec = tasks.run_chunk({"root": str(tmp_path), "job_id": JOB, "spec": spec.dumps(), "chunk": 0})
    assert rec["status"] == "dismissed"
    assert not (tmp_path / JOB / "result.zarr").exists() and not store.chunk_records()


def test_stops_at_block_boundary(tmp_path, monkeypatch):
    from worker.kinds import simulation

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


@pytest.mark.parametrize("key, ok", [("zarr.json", True), ("lle/c/0/1", True), ("../x", False), ("a/../b", False),
                                     ("/etc/passwd", False), ("", False), ("a\\b", False), ("a//b", False), (".", False)])
def test_valid_store_key(key, ok):
    assert valid_store_key(key) is ok
