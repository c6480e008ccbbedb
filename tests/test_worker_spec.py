"""ScanSpec, axes and kind options: validation naming the field, defaults, JSON round trip."""

from __future__ import annotations

import numpy as np
import pytest

from rayduff_kernels import ScanOptions
from worker.axes import axis_values
from worker.registry import KINDS, get_kind
from worker.spec import LimitExceeded, ScanSpec

F3 = {"F": {"start": 0, "stop": 1, "num": 3}}


def test_axis_forms():
    np.testing.assert_array_equal(axis_values("F", {"start": 0, "stop": 1, "num": 3}), [0, 0.5, 1])
    np.testing.assert_array_equal(axis_values("x0", {"values": [3, -1]}), [3.0, -1.0])
    np.testing.assert_array_equal(axis_values("F", {"start": 2, "stop": 2, "num": 1}), [2.0])


@pytest.mark.parametrize("name, spec, message", [
    ("F", {"start": 0, "stop": 1, "num": 0}, "axes.F.num: must be >= 1"),
    ("F", {"start": 0, "stop": 1, "num": 2.0}, "axes.F.num: must be an integer"),
    ("F", {"start": 0, "stop": 1}, "axes.F.num: required"),
    ("F", {"start": 0, "stop": 1, "num": 2, "values": [1]}, "axes.F: give either"),
    ("F", {"values": [1, float("nan")]}, "axes.F.values[1]: must be finite"),
    ("F", {"start": float("inf"), "stop": 1, "num": 2}, "axes.F.start: must be finite"),
    ("F", {"values": []}, "axes.F.values: must hold at least 1"),
    ("Omega", {"start": 0, "stop": 1, "num": 3}, "axes.Omega.start: Omega must be > 0"),
    ("Omega", {"start": 1, "stop": -1, "num": 3}, "axes.Omega.stop: Omega must be > 0"),
    ("lam", {"values": [1]}, "axes.lam: spell it 'lambda'"),
    ("G", {"values": [1]}, "axes.G: unknown parameter"),
    ("F", [0, 1, 3], "axes.F: must be an object"),
])
def test_axis_errors_name_the_field(name, spec, message):
    with pytest.raises(ValueError) as e:
        axis_values(name, spec)
    assert str(e.value).startswith(message), str(e.value)


@pytest.mark.parametrize("kind, inputs, message", [
    ("lyapunov", {"axes": F3, "params": {"Omega": 0}}, "params.Omega: must be > 0"),
    ("lyapunov", {"axes": F3, "params": {"Q": 1}}, "params.Q: unknown parameter"),
    ("lyapunov", {"axes": F3, "params": {"F": 1}}, "axes.F: also given in params"),
    ("lyapunov", {"axes": F3, "options": {"samples": 2}}, "options.samples: unknown option for kind lyapunov"),
    ("lyapunov", {"axes": F3, "options": {"periods": -1}}, "options.periods: must be >= 1"),
    ("bifurcation", {"axes": F3, "options": {"samples": 400}}, "options.samples: must be <= periods"),
    ("lyapunov", {"axes": {}}, "axes: kind lyapunov takes 1 to 2 axes, got 0"),
    ("basin", {"axes": F3}, "axes: kind basin takes 2 axes, got 1"),
    ("amplitude", {"axes": {"v0": {"values": [1]}}}, "axes.v0: not an axis of kind amplitude"),
    ("trajectory", {"axes": {**F3, "alpha": {"values": [0]}}}, "axes: kind trajectory takes 0 to 1 axes"),
    ("lyapunov", {"axes": F3, "bogus": {}}, "inputs.bogus: unknown input"),
    ("nope", {}, "kind: unknown kind 'nope'"),
])
def test_spec_errors_name_the_field(kind, inputs, message):
    with pytest.raises(ValueError) as e:
        ScanSpec.parse(kind, inputs)
    assert str(e.value).startswith(message), str(e.value)


def test_points_limit_checked_before_arrays_exist():
    with pytest.raises(LimitExceeded, match=r"^axes\.F\.num: the scan has 1000000000000 points"):
        ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 10**12}}}, max_points=10**6)


def test_defaults_and_round_trip_keep_axis_order():
    s = ScanSpec.parse("lyapunov", {"axes": {"gamma": {"values": [1, 2]}, "F": F3["F"]}, "params": {"lambda": 2}})
    assert list(s.axes) == ["gamma", "F"] and s.shape == (2, 3)
    assert s.fixed["lambda"] == 2.0 and s.fixed["Omega"] == 1.0 and "F" not in s.fixed
    assert s.scan_options == ScanOptions(samples=1)
    back = ScanSpec.from_json(s.dumps())
    assert list(back.axes) == ["gamma", "F"] and back.options == s.options
    # stored with sorted keys (the ledger does that): the order survives
    import json
    back2 = ScanSpec.from_json(json.dumps(s.to_json(), sort_keys=True))
    assert list(back2.axes) == ["gamma", "F"]


def test_basin_default_axes():
    s = ScanSpec.parse("basin", {})
    assert list(s.axes) == ["x0", "v0"] and s.shape == (101, 101)


def test_kind_options_derive_from_scan_options():
    described = ScanOptions.describe()
    for kind in KINDS.values():
        for name, opt in kind.options().items():
            if name in kind.scan_options:
                d = described[name]
                assert opt.description == d["description"] and opt.minimum == d.get("minimum")
    assert get_kind("bifurcation").resolve_options({"periods": 50})["samples"] == 50
    assert get_kind("trajectory").options()["periods"].default == 20
