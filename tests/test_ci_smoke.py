"""The CI smoke check (.ci/smoke.py) has a valid example request for every registered kind.

.ci/run's first stage submits one example job of every kind the fresh server lists, and fails
when a kind has none; this test finds a missing or invalid example in the suite, before CI does.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from worker.registry import KINDS
from worker.spec import ScanSpec

_SMOKE = Path(__file__).resolve().parents[1] / ".ci" / "smoke.py"


def _examples() -> dict:
    spec = importlib.util.spec_from_file_location("ci_smoke", _SMOKE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.EXAMPLES


def test_every_registered_kind_has_a_smoke_example():
    assert sorted(_examples()) == sorted(KINDS)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_each_smoke_example_is_a_valid_request(kind):
    example = _examples().get(kind)
    assert example is not None, f"no example for {kind} in .ci/smoke.py"
    spec = ScanSpec.parse(kind, example)
    assert spec.kind == kind
