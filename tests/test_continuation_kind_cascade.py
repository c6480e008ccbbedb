"""A period-doubling cascade as a request: the continuation kind with ``cascade_doublings``.

At the issue's Fig. 1 parameters with gamma = -1 (tests/test_continuation_cascade.py: the x ~ +1
orbit grown from the equilibrium (1, 0) at F = 0 doubles at F = 0.4540826, 0.4647439, 0.4675362,
0.4681492, 0.4682816, 0.4683099, each confirmed there by brute-force simulation), a request for
six doublings stores each doubling's F and period and the interval ratios, which tend to
Feigenbaum's delta = 4.669202 (a published constant, not this code's output): the last of them
within 1 %. The task runs as a worker runs it (the kind's compute_block), the spec parsed from the
request as the service parses it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from worker.kinds.continuation import CASCADE_STOPS
from worker.planning import plan
from worker.spec import ScanSpec

FIG1 = dict(alpha=0.0, beta=0.5, k1=0.5, k2=0.5, mu=0.5, eps=1.0, Omega=1.0, gamma=-1.0, **{"lambda": 1.0})
FEIGENBAUM = 4.669201609
#: The doublings of tests/test_continuation_cascade.py, each confirmed by simulation there.
DOUBLINGS = (0.4540826135, 0.4647438799, 0.4675361771, 0.4681492469, 0.4682815511, 0.4683099252)


@pytest.mark.timeout(600)
def test_a_cascade_request_gives_the_doublings_and_ratios_towards_feigenbaums_delta():
    spec = ScanSpec.parse("continuation", {
        "params": FIG1, "parameter": "F", "range": [0.0, 1.0],
        "seeds": [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0}],
        "options": {"cascade_doublings": 6}})
    (_, block), = list(plan(spec))
    out = spec.kind_obj.compute_block(spec, block, lambda: False)
    values = out["cascade_value"][0]
    assert CASCADE_STOPS[int(out["cascade_stop"][0])] == "done"
    assert out["cascade_period"][0].tolist() == [1, 2, 4, 8, 16, 32]
    np.testing.assert_allclose(values, DOUBLINGS, rtol=0, atol=1e-8)
    ratios = out["feigenbaum_ratio"][0]
    assert np.isnan(ratios[:2]).all()
    d = np.diff(values)
    np.testing.assert_allclose(ratios[2:], d[:-1] / d[1:], rtol=1e-12)
    assert abs(ratios[-1] / FEIGENBAUM - 1) < 0.01
    assert np.all(np.abs(ratios[3:] / FEIGENBAUM - 1) < np.abs(ratios[2:-1] / FEIGENBAUM - 1))  # converging
    # the branch itself is the ordinary one: through the whole range, its first doubling the cascade's first
    kinds = out["bifurcation_kind"][0]
    first_pd = out["bifurcation_value"][0][kinds == 2][0]
    assert math.isclose(first_pd, values[0], abs_tol=1e-9)


def test_the_cascade_option_is_checked_and_off_by_default():
    base = {"params": FIG1, "parameter": "F", "range": [0.0, 1.0],
            "seeds": [{"from": "state", "x": 1.0, "v": 0.0, "value": 0.0}]}
    spec = ScanSpec.parse("continuation", base)
    assert spec.options["cascade_doublings"] == 0
    assert "cascade_value" not in {v.name for v in spec.kind_obj.variables(spec)}
    with pytest.raises(ValueError, match="cascade_doublings"):
        ScanSpec.parse("continuation", {**base, "options": {"cascade_doublings": 13}})
