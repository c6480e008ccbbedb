"""The public Python API of rayduff_kernels: validation, shapes, the on-disk compile cache."""

import json
import subprocess
import sys
import time

import numpy as np
import pytest

import rayduff_kernels as rk


def test_public_names_defaults_and_units_come_from_the_model():
    names = [p.name for p in rk.PARAMETERS]
    assert names == ["eps", "mu", "beta", "k1", "k2", "gamma", "alpha", "lambda", "F", "Omega"]
    assert [p.name for p in rk.INITIAL_CONDITIONS] == ["x0", "v0"]
    assert all(p.unit == "1" and p.description for p in rk.FIELDS)
    assert rk.get_field("lam").name == "lambda"


@pytest.mark.parametrize(
    "params, field",
    [
        ({"nope": 1.0}, "nope"),
        ({"F": float("nan")}, "F"),
        ({"mu": float("inf")}, "mu"),
        ({"Omega": 0.0}, "Omega"),
        ({"Omega": -1.0}, "Omega"),
        ({"F": "abc"}, "F"),
        ({"F": np.zeros(3), "mu": np.zeros(4)}, "parameters"),
    ],
)
def test_bad_parameters_raise_value_error_naming_the_field(params, field):
    with pytest.raises(ValueError) as err:
        rk.simulate(params, {"transient_periods": 0, "periods": 2, "samples": 1})
    assert str(err.value).startswith(repr(field) if field != "parameters" else "parameters")


@pytest.mark.parametrize(
    "options, field",
    [({"periods": 0}, "periods"), ({"max_step": -1.0}, "max_step"), ({"check": "maybe"}, "check"),
     ({"bogus": 1}, "bogus"), ({"samples": 10, "periods": 5}, "samples"), ({"accuracy": float("nan")}, "accuracy"),
     ({"transient_periods": 1.5}, "transient_periods")],
)
def test_bad_options_raise_value_error_naming_the_option(options, field):
    with pytest.raises(ValueError) as err:
        rk.simulate({}, options)
    assert str(err.value).startswith(repr(field))


def test_shapes_broadcast_and_lambda_is_the_public_name():
    r = rk.simulate({"F": np.linspace(0, 1, 3)[:, None], "lambda": np.array([0.5, 1.0]), "x0": 0.1, "v0": 0.0},
                    {"transient_periods": 2, "periods": 4, "samples": 3, "check": "all"})
    assert r["x"].shape == (3, 2, 3) and r["lle"].shape == (3, 2) and r["regime"].dtype == np.int8
    assert set(np.unique(r["resolved"])) <= {0, 1}


def test_trajectory_points_include_the_stroboscopic_samples():
    # duration fixed: samples at t = (3 + n) T are compared (adaptive runs end when settled)
    opts = {"transient_periods": 3, "periods": 5, "samples": 5, "check": "none", "duration": "fixed"}
    tr = rk.trajectory({"F": [0.2, 0.4]}, opts, periods=5, points_per_period=16)
    # trajectory rounds the 315 steps per period (T/max_step) up to 320, a multiple of 16
    sim = rk.simulate({"F": [0.2, 0.4]}, dict(opts, min_steps_per_period=320), tangents=0)
    assert tr["x"].shape == (2, 80) and tr["x_strobe"].shape == (2, 5)
    np.testing.assert_array_equal(tr["x"][:, 15::16], tr["x_strobe"])
    T = 2 * np.pi
    np.testing.assert_allclose(tr["t"][0, 15::16], T * (3 + np.arange(1, 6)))
    np.testing.assert_allclose(tr["x_strobe"], sim["x"], atol=1e-6)


def test_a_new_process_finds_the_compiled_kernels_on_disk():
    """A second process compiles nothing: every kernel it runs is loaded from numba's on-disk cache
    (its dispatchers count no cache miss). Counted, not timed: the machine is shared."""
    code = (
        "import json; import rayduff_kernels as rk; import worker.warmup as w; "
        "rk.simulate({'F': [0.1, 0.2]}, {'transient_periods': 1, 'periods': 4, 'samples': 2, 'check': 'all'}); "
        "print(json.dumps(w._cache_misses()))"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # fills the cache if empty
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == 0


def test_check_in_two_parts_equals_simulate():
    """half_step + resolution_agreement on the selected points reproduce simulate's `resolved`."""
    p = {"F": np.linspace(0, 3, 300), "Omega": 1.0, "x0": 1.0, "v0": 1.0}
    o = {"periods": 50, "samples": 20, "transient_periods": 50, "check": "sample", "check_fraction": 0.3}
    full = rk.simulate(p, o)
    sel = rk.check_selection(p, o)
    assert 0.2 < sel.mean() < 0.4
    coarse = rk.simulate(p, dict(o, check="none"))
    assert set(np.unique(coarse["resolved"])) <= {-1, 0}
    fine = rk.half_step({**p, "F": p["F"][sel]}, o)
    assert fine["step"].shape == (sel.sum(),)
    np.testing.assert_allclose(fine["step"], 2 * np.pi / (2 * coarse["steps_per_period"][sel]))
    ok = rk.resolution_agreement({k: coarse[k][sel] for k in rk.CHECK_KEYS}, fine, o)
    resolved = coarse["resolved"].copy()
    resolved[sel] = np.where(resolved[sel] == 0, 0, ok)
    np.testing.assert_array_equal(resolved, full["resolved"])
    # the selection is a property of each point: a sub-grid selects the same points
    np.testing.assert_array_equal(rk.check_selection({**p, "F": p["F"][::3]}, o), sel[::3])


def test_a_running_kernel_lets_other_python_threads_run():
    """The compiled loop releases the GIL: a dask worker's event loop (or any other thread) keeps
    running while its compute thread integrates. Held, a second thread stalls for the whole call."""
    import threading

    params = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3,
              "lambda": 1.0, "x0": 0.5, "v0": 0.0, "Omega": 1.0, "F": np.linspace(0.0, 3.0, 512)}
    options = {"transient_periods": 300, "periods": 300, "samples": 1, "check": "none", "duration": "fixed"}
    rk.simulate(dict(params, F=np.zeros(2)), {"transient_periods": 1, "periods": 2, "samples": 1})  # compiled
    stop = threading.Event()
    worst = []

    def ticker():
        last = time.perf_counter()
        longest = 0.0
        while not stop.is_set():
            now = time.perf_counter()
            longest = max(longest, now - last)
            last = now
        worst.append(longest)

    thread = threading.Thread(target=ticker)
    thread.start()
    try:
        t0 = time.perf_counter()
        rk.simulate(params, options)  # one step count: a single compiled call
        took = time.perf_counter() - t0
    finally:
        stop.set()
        thread.join()
    assert took > 0.3, "the call is too short for the test to tell"
    assert worst[0] < took / 2, (worst[0], took)
