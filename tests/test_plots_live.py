"""Each plot kind rendered from a real small job: the server's PNG (size, not blank) and the
figure drawn from the dataset read over HTTP (panels, labels from long_name/units)."""

from __future__ import annotations

import pytest

from rayduff import Client

from test_plots import check_plot, check_png

QUICK = {"transient_periods": 20, "periods": 20, "check": "none"}
JOBS = {
    "bifurcation": dict(axes={"F": (0, 20, 8)}, options={**QUICK, "samples": 10}),
    "lyapunov-1d": dict(kind="lyapunov", axes={"F": (0, 20, 6)}, options=QUICK),
    "lyapunov-2d": dict(kind="lyapunov", axes={"F": (0, 20, 5), "alpha": (0, 1, 4)}, options=QUICK),
    "basin": dict(axes={"x0": (-2, 2, 6), "v0": (-2, 2, 5)}, options=QUICK),
    "amplitude": dict(params={"gamma": -1.0, "alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.5},
                      axes={"F": (0, 2, 9), "Omega": [1.0, 1.5]},
                      options={"sweep_transient_periods": 20, "sweep_average_periods": 5, "hb_steps_per_period": 64}),
    "trajectory": dict(axes={"F": [5.0, 10.0, 15.0]}, options={"transient_periods": 10, "periods": 5}),
}


@pytest.fixture(scope="module")
def finished(live_server):
    """Submit all jobs at once (the cluster runs them together); each test waits for its own."""
    with Client(live_server) as client:
        jobs = {}
        for name, spec in JOBS.items():
            kind = spec.get("kind", name)
            jobs[name] = client.submit(kind, params=spec.get("params"), axes=spec["axes"], options=spec["options"])
        yield jobs


@pytest.mark.parametrize("name", list(JOBS))
def test_plot_of_a_real_job(finished, name):
    job = finished[name]
    job.wait(timeout=300)
    check_png(job.plot())
    ds = job.dataset().load()
    check_plot(ds)
