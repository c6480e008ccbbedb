"""Must show 1: every kind submitted over HTTP to a real server (2-worker LocalCluster), polled to
successful, opened with xarray over HTTP, and equal to the kernels called directly on the
same grid; coordinates, attributes and CF flags present."""

from __future__ import annotations

import json
import warnings

import httpx
import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk
from rayduff_kernels import ScanOptions
from rayduff_kernels.model import DEFAULTS, FIELD_NAMES, get_field
from rayduff_kernels.types import REGIME_FLAGS, RESOLVED_FLAGS, fill_value

from conftest import run_job

pytestmark = pytest.mark.timeout(300)

SIM = {"transient_periods": 30, "periods": 40, "warmup_periods": 5}


def open_http(url: str, job_id: str) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr").load()


def check_common(ds: xr.Dataset, job_id: str, kind: str, inputs: dict, axes: list[str]):
    attrs = ds.attrs
    assert attrs["job_id"] == job_id and attrs["kind"] == kind
    assert attrs["Conventions"] == "CF-1.10"
    assert attrs["job_status"] == "successful" and attrs["job_finished"]
    for key in ("created", "history", "software_versions", "request"):
        assert attrs[key]
    assert json.loads(attrs["request"])["inputs"]["axes"] == inputs.get("axes", json.loads(attrs["request"])["inputs"]["axes"])
    versions = json.loads(attrs["software_versions"])
    assert {"numpy", "zarr", "xarray", "dask", "python"} <= set(versions)
    for name in FIELD_NAMES:  # every fixed parameter is a global attribute
        if name not in axes:
            assert attrs[name] == inputs.get("params", {}).get(name, DEFAULTS[name]), name
        else:
            assert name not in attrs
    for name in axes:
        f = get_field(name)
        assert ds[name].attrs["long_name"] == f.long_name and ds[name].attrs["units"] == f.unit


def check_flags(ds):
    assert list(ds.regime.attrs["flag_values"]) == REGIME_FLAGS["flag_values"]
    assert ds.regime.attrs["flag_meanings"] == REGIME_FLAGS["flag_meanings"]
    # stored int8 with the reserved fill value (decoded: float, NaN where not computed; none here)
    assert ds.regime.encoding["dtype"] == np.int8 and ds.regime.encoding["_FillValue"] == fill_value("int8")
    assert not np.isnan(ds.regime.values).any()
    if "resolved" in ds:
        assert list(ds.resolved.attrs["flag_values"]) == RESOLVED_FLAGS["flag_values"]
        assert ds.resolved.attrs["flag_meanings"] == RESOLVED_FLAGS["flag_meanings"]


def grid(axes: dict) -> dict[str, np.ndarray]:
    """The full grid (ij order) of ``{name: {start, stop, num}}`` axes, for a direct kernel call."""
    vals = [np.linspace(a["start"], a["stop"], a["num"]) if "num" in a else np.asarray(a["values"], float)
            for a in axes.values()]
    return dict(zip(axes, np.meshgrid(*vals, indexing="ij")))


def test_lyapunov_map(live_server):
    inputs = {
        "params": {"Omega": 1.2, "alpha": 0.2},
        "axes": {"F": {"start": 0.0, "stop": 2.0, "num": 6}, "gamma": {"values": [0.5, 1.0, 1.5, -0.5]}},
        "options": {**SIM, "chunk_points": 5},
    }
    job_id = run_job(live_server, "lyapunov", inputs)
    info = httpx.get(f"{live_server}/jobs/{job_id}").json()
    assert info["progress"] == 100 and info["chunks"] > 1
    ds = open_http(live_server, job_id)
    assert ds.sizes == {"F": 6, "gamma": 4}
    check_common(ds, job_id, "lyapunov", inputs, ["F", "gamma"])
    check_flags(ds)
    direct = rk.simulate({**inputs["params"], **grid(inputs["axes"])}, ScanOptions(**SIM, samples=1), tangents=2)
    for name in ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved"):
        np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)
    np.testing.assert_array_equal(ds.gamma.values, [0.5, 1.0, 1.5, -0.5])


def test_bifurcation(live_server):
    inputs = {"params": {"Omega": 1.0}, "axes": {"F": {"start": 0.2, "stop": 3.0, "num": 10}},
              "options": {**SIM, "samples": 7, "chunk_points": 3}}
    job_id = run_job(live_server, "bifurcation", inputs)
    ds = open_http(live_server, job_id)
    assert ds.sizes == {"F": 10, "sample": 7}
    check_common(ds, job_id, "bifurcation", inputs, ["F"])
    check_flags(ds)
    direct = rk.simulate({**inputs["params"], **grid(inputs["axes"])}, ScanOptions(**SIM, samples=7), tangents=1)
    for name in ("x", "v", "lle", "regime", "period", "escape_time", "resolved"):
        np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)
    assert ds.x.dims == ("F", "sample")


def test_basin_default_axes_and_given(live_server):
    inputs = {"params": {"F": 0.8}, "axes": {"x0": {"start": -1.5, "stop": 1.5, "num": 5},
                                             "v0": {"start": -1.0, "stop": 1.0, "num": 4}},
              "options": {**SIM, "chunk_points": 6, "check": "all"}}
    job_id = run_job(live_server, "basin", inputs)
    ds = open_http(live_server, job_id)
    assert {d: ds.sizes[d] for d in ("x0", "v0")} == {"x0": 5, "v0": 4}
    # the attractor catalogue's dimensions beside the grid's (worker/job_attractors.py)
    assert set(ds.sizes) == {"x0", "v0", "attractor_id", "attractor_point", "separation"}
    assert ds.attractor.dims == ("x0", "v0") and ds.attractor_kind.dims == ("attractor_id",)
    np.testing.assert_array_equal(ds.attractor.values == -1, ds.regime.values == 0)  # escape keeps its own id
    check_common(ds, job_id, "basin", inputs, ["x0", "v0"])
    check_flags(ds)
    direct = rk.simulate({**inputs["params"], **grid(inputs["axes"])},
                         ScanOptions(**SIM, samples=1, check="all"), tangents=2)
    for name in ("lle", "lle2", "regime", "period", "escape_time", "resolved"):
        np.testing.assert_array_equal(ds[name].values, direct[name], err_msg=name)
    assert set(np.unique(ds.resolved.values)) <= {0, 1}  # every point checked

    # no axes: the kind's defaults (x0, v0); only the description is checked (it is a big grid)
    desc = httpx.get(f"{live_server}/processes/basin").json()
    assert set(desc["inputs"]["axes"]["default"]) == {"x0", "v0"}


def test_amplitude_family(live_server):
    opts = {"hb_steps_per_period": 64, "sweep_transient_periods": 20, "sweep_average_periods": 10, "chunk_points": 5}
    inputs = {"params": {"F": 0.5}, "axes": {"Omega": {"start": 0.6, "stop": 1.6, "num": 5},
                                             "alpha": {"values": [0.1, 0.3]}},
              "options": opts}
    job_id = run_job(live_server, "amplitude", inputs)
    ds = open_http(live_server, job_id)
    assert ds.sizes["Omega"] == 5 and ds.sizes["alpha"] == 2 and ds.sizes["branch"] == 8 and ds.sizes["root"] == 10
    check_common(ds, job_id, "amplitude", inputs, ["Omega", "alpha"])
    omega = np.linspace(0.6, 1.6, 5)
    for j, alpha in enumerate([0.1, 0.3]):
        params = {"F": 0.5, "alpha": alpha}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            hb = rk.harmonic_balance(params, "Omega", omega, max_branches=8, steps_per_period=64)
        pp = rk.paper_polynomial(params, "Omega", omega, max_roots=10)
        sw = rk.amplitude_sweep(params, "Omega", omega, ScanOptions(), transient_periods=20, average_periods=10)
        for name in ("A", "xi", "phase", "stable", "floquet"):
            np.testing.assert_array_equal(ds[name].isel(alpha=j).values, hb[name], err_msg=name)
        np.testing.assert_array_equal(ds.paper_A.isel(alpha=j).values, pp["A"])
        for key in ("up_A", "up_xi", "down_A", "down_xi", "up_escaped", "down_escaped"):
            np.testing.assert_array_equal(ds[f"sweep_{key}"].isel(alpha=j).values, sw[key], err_msg=key)
    assert ds.A.dims == ("Omega", "alpha", "branch")
    for flag in ("stable", "shooting_converged", "sweep_up_escaped", "sweep_down_escaped"):  # 0/1, can be missing
        assert ds[flag].encoding["dtype"] == np.int8 and list(ds[flag].attrs["flag_values"]) == [0, 1], flag
        assert set(np.unique(ds[flag].values)) <= {0, 1}, flag


def test_trajectory_cases(live_server):
    opts = {"transient_periods": 10, "periods": 3, "points_per_period": 8}
    inputs = {"params": {"Omega": 1.1}, "axes": {"F": {"values": [0.3, 1.0, 2.5]}}, "options": {**opts, "chunk_points": 2}}
    job_id = run_job(live_server, "trajectory", inputs)
    ds = open_http(live_server, job_id)
    assert ds.sizes == {"case": 3, "time": 24, "strobe": 3}
    assert ds.F.dims == ("case",) and ds.F.attrs["units"] == "1"
    check_common(ds, job_id, "trajectory", inputs, ["F"])
    for i, F in enumerate([0.3, 1.0, 2.5]):
        direct = rk.trajectory({"Omega": 1.1, "F": F}, ScanOptions(transient_periods=10), periods=3, points_per_period=8)
        for name in ("t", "x", "v", "x_strobe", "v_strobe"):
            np.testing.assert_array_equal(ds[name].isel(case=i).values, direct[name], err_msg=name)

    # no axis: one case at the fixed parameters
    one = run_job(live_server, "trajectory", {"options": opts})
    ds1 = open_http(live_server, one)
    assert ds1.sizes["case"] == 1
    direct = rk.trajectory({}, ScanOptions(transient_periods=10), periods=3, points_per_period=8)
    np.testing.assert_array_equal(ds1.x.isel(case=0).values, direct["x"])


def test_results_links_netcdf_plot(live_server, tmp_path):
    inputs = {"axes": {"F": {"start": 0.0, "stop": 1.0, "num": 4}}, "options": {**SIM, "chunk_points": 2}}
    job_id = run_job(live_server, "lyapunov", inputs)
    doc = httpx.get(f"{live_server}/jobs/{job_id}/results").json()
    assert doc["zarr"]["href"].endswith(f"/jobs/{job_id}/zarr")
    nc = httpx.get(doc["netcdf"]["href"], timeout=60)
    assert nc.status_code == 200 and nc.headers["content-type"] == "application/x-netcdf"
    path = tmp_path / "r.nc"
    path.write_bytes(nc.content)
    with xr.open_dataset(path, engine="h5netcdf") as local:
        ds = open_http(live_server, job_id)
        xr.testing.assert_identical(local.load(), ds)
    png = httpx.get(doc["plot"]["href"], timeout=120)
    assert png.status_code in (200, 501), png.text
    if png.status_code == 200:
        assert png.content[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert png.headers["content-type"] == "application/problem+json"


def test_same_result_one_chunk_or_many(live_server):
    base = {"params": {"Omega": 0.9}, "axes": {"F": {"start": 0.0, "stop": 2.5, "num": 9}, "alpha": {"values": [0.0, 0.4]}}}
    opts = {**SIM, "check_fraction": 0.5}
    a = run_job(live_server, "lyapunov", {**base, "options": {**opts, "chunk_points": 1000}})
    b = run_job(live_server, "lyapunov", {**base, "options": {**opts, "chunk_points": 1}})
    ia, ib = (httpx.get(f"{live_server}/jobs/{j}").json() for j in (a, b))
    # one task per chunk, plus one check task: the checked points (one step count, < 64) pooled
    F, alpha = np.meshgrid(np.linspace(0.0, 2.5, 9), [0.0, 0.4], indexing="ij")
    grid = {"Omega": 0.9, "F": F, "alpha": alpha}
    kernel_opts = ScanOptions.from_mapping({**opts, "samples": 1})  # what the lyapunov kind gives the kernels
    checked = rk.check_selection(grid, kernel_opts)
    assert 0 < checked.sum() < 18
    assert ia["chunks"] == 1 + 1 and ib["chunks"] == 18 + 1
    da, db = open_http(live_server, a), open_http(live_server, b)
    xr.testing.assert_identical(da.drop_attrs(deep=False), db.drop_attrs(deep=False))
    direct = rk.simulate(grid, kernel_opts)
    np.testing.assert_array_equal(db["resolved"].values, direct["resolved"])
    assert (db["resolved"].values[checked] >= 0).all() and (db["resolved"].values[~checked] == -1).all()
