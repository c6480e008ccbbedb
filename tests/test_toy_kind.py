"""A scan kind defined in this one file and declared by one entry point is validated, planned,
computed, served and plotted by the live service, with no other file edited (issue 14: "a kind
is one place"; issue 21: found through the ``rayduff.kinds`` entry-point group).

The kind, ``linear_response``, is the closed-form stationary amplitude of the linearised
oscillator, A = F / sqrt((gamma - Omega^2)^2 + (eps*mu*Omega)^2), over one or two parameters,
times an option of its own (``gain``); a stage task of its own, run once every chunk is done,
reads them all back and writes their largest value (a job-level reduce, as an attractor
catalogue's merge is). It is installed the way any distribution declares a kind: a
``*.dist-info`` folder (``METADATA`` and ``entry_points.txt``, ``linear_response =
test_toy_kind:LinearResponse``) on the import path, of this process and of a server started
for the test (the kind registry reads the group in the service and in every dask worker), and
the test drives that server over HTTP like any client.
"""

from __future__ import annotations

import os

import httpx
import numpy as np
import pytest
import xarray as xr

from conftest import REPO, ServerProcess, run_job
from rayduff_kernels.model import FIELD_NAMES
from worker.grid import grid_points
from worker.kind_support import plotting as P
from worker.kind_support.base import Kind, Option, Variable
from worker.registry import ENTRY_POINT_GROUP, KINDS, entry_point_kinds
from worker.types import StageTask

# every test here uses toy_server, which starts a server (conftest is not imported at the top: a server imports this module)
pytestmark = pytest.mark.timeout(300)

GAIN = Option("gain", "number", 1.0, "factor applied to the amplitude (dimensionless)", minimum=0.0, maximum=10.0)


class LinearResponse(Kind):
    """The toy kind: everything a kind needs, in one class."""

    name = "linear_response"
    title = "Linear response (toy kind of the tests)"
    description = "A = F / sqrt((gamma - Omega^2)^2 + (eps*mu*Omega)^2), times gain, over one or two parameters."
    min_axes, max_axes = 1, 2
    axis_names = tuple(n for n in FIELD_NAMES if n not in ("x0", "v0"))
    extra_options = (GAIN,)
    marker = "A"

    def variables(self, spec):
        return [Variable("A", tuple(spec.axes), "float64", {"long_name": "linear response amplitude", "units": "1"}),
                Variable("A_max", (), "float64", {"long_name": "largest amplitude of the map", "units": "1"})]

    def stage_tasks(self, spec, plan):
        return (StageTask("largest", depends_on=tuple(range(plan.n_chunks))),)

    def run_stage_task(self, spec, task, store, should_stop):
        group = store.open_group("r+")
        group["A_max"][...] = float(np.max(group["A"][...]))
        return 1

    def compute_block(self, spec, block, should_stop):
        shape, points = grid_points(spec, block)
        p = {**spec.fixed, **points}
        eps, mu, gamma, F, W = (np.asarray(p[k], dtype=float) for k in ("eps", "mu", "gamma", "F", "Omega"))
        A = spec.options["gain"] * F / np.sqrt((gamma - W ** 2) ** 2 + (eps * mu * W) ** 2)
        return {"A": np.broadcast_to(A, (int(np.prod(shape)),)).reshape(shape)}  # A_max: the stage task's

    def plot(self, ds):
        fig = P.Figure(figsize=(6, 4), layout="constrained")
        ax = fig.add_subplot()
        dim = ds["A"].dims[0]
        ax.plot(ds[dim].values, ds["A"].values.reshape(ds.sizes[dim], -1))
        ax.set_xlabel(P.label(ds[dim], dim))
        ax.set_ylabel(P.label(ds["A"], "A"))
        return fig


def install_entry_point(folder) -> str:
    """A distribution declaring this module's kind in the group ``rayduff.kinds``, written as a
    ``dist-info`` folder into ``folder`` (what ``pip install`` would leave there); ``folder``, to
    put on the import path."""
    info = folder / "rayduff_toy_kind-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: rayduff-toy-kind\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nlinear_response = test_toy_kind:LinearResponse\n")
    return str(folder)


@pytest.fixture(scope="module")
def toy_server(tmp_path_factory):
    site = install_entry_point(tmp_path_factory.mktemp("toy_site"))
    tests = str(REPO / "tests")
    env = {"PYTHONPATH": os.pathsep.join(filter(None, [site, tests, os.environ.get("PYTHONPATH")]))}
    server = ServerProcess(tmp_path_factory.mktemp("toy") / "data", env=env).start()
    try:
        yield server.url
    finally:
        server.stop()


def test_the_entry_point_names_the_toy_kind(tmp_path, monkeypatch):
    assert "linear_response" not in KINDS  # not installed in this process: nothing but the entry point adds it
    assert not [k for k in entry_point_kinds() if k.name == "linear_response"]
    monkeypatch.syspath_prepend(install_entry_point(tmp_path))
    found = [k for k in entry_point_kinds() if k.name == "linear_response"]
    assert len(found) == 1 and type(found[0]) is LinearResponse and found[0].extra_options == (GAIN,)


@pytest.mark.live  # toy_server starts one (this module is imported by it, so no conftest fixture)
def test_the_toy_kind_is_a_process(toy_server):
    ids = [p["id"] for p in httpx.get(f"{toy_server}/processes", params={"limit": 100}).json()["processes"]]
    assert "linear_response" in ids
    desc = httpx.get(f"{toy_server}/processes/linear_response").json()
    assert desc["options"]["gain"]["maximum"] == 10.0


@pytest.mark.live  # toy_server starts one (this module is imported by it, so no conftest fixture)
def test_the_toy_kind_is_validated(toy_server):
    r = httpx.post(f"{toy_server}/processes/linear_response/execution",
                   json={"inputs": {"axes": {"F": {"values": [1.0]}}, "options": {"gain": 11}}})
    assert r.status_code == 422 and r.json()["field"] == "inputs.options.gain", r.text
    r = httpx.post(f"{toy_server}/processes/linear_response/execution",
                   json={"inputs": {"axes": {"x0": {"values": [1.0]}}}})
    assert r.status_code == 422 and r.json()["field"] == "inputs.axes.x0", r.text


@pytest.mark.live  # toy_server starts one (this module is imported by it, so no conftest fixture)
def test_the_toy_kind_is_planned_computed_served_and_plotted(toy_server):
    F = np.linspace(0.1, 1.0, 7)
    W = np.linspace(0.5, 1.5, 300)  # 2100 points: several chunks (default 1/8 of the grid)
    job = run_job(toy_server, "linear_response", {
        "params": {"gamma": 1.0, "eps": 1.0, "mu": 0.2},
        "axes": {"F": {"values": F.tolist()}, "Omega": {"start": 0.5, "stop": 1.5, "num": 300}},
        "options": {"gain": 2.0}})
    info = httpx.get(f"{toy_server}/jobs/{job}").json()
    assert info["chunks"] > 2 and info["chunksDone"] == info["chunks"], info  # chunks and the stage task
    ds = xr.open_zarr(f"{toy_server}/jobs/{job}/zarr", consolidated=True)
    expected = 2.0 * F[:, None] / np.sqrt((1.0 - W[None, :] ** 2) ** 2 + (0.2 * W[None, :]) ** 2)
    np.testing.assert_allclose(ds["A"].values, expected, rtol=1e-12)
    assert float(ds["A_max"]) == pytest.approx(expected.max(), rel=1e-12)  # after every chunk
    assert ds.attrs["kind"] == "linear_response" and ds.attrs["job_status"] == "successful"
    png = httpx.get(f"{toy_server}/jobs/{job}/plot.png", timeout=60)
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
