"""Chunk planning: blocks tile the grid exactly once and match the zarr chunks."""

from __future__ import annotations

import itertools
import math

import pytest

from worker.planning import Plan, choose_chunks, plan
from worker.spec import ScanSpec


@pytest.mark.parametrize("shape, points", [((5,), 2), ((3, 4), 5), ((7, 7), 6), ((101, 101), 256), ((1,), 1000), ((9, 2), 1)])
def test_blocks_tile_the_grid_once(shape, points):
    p = Plan(tuple("ab"[: len(shape)]), shape, choose_chunks(shape, points))
    seen = set()
    for _, block in p:
        assert math.prod(s.stop - s.start for s in block.values()) <= max(points, 1) or points < 1
        for idx in itertools.product(*(range(s.start, s.stop) for s in block.values())):
            assert idx not in seen
            seen.add(idx)
    assert len(seen) == math.prod(shape)


def test_even_pieces_and_unsplit_dims():
    assert choose_chunks((600,), 256) == (200,)
    assert choose_chunks((7,), 6) == (4,)
    assert choose_chunks((50, 7), 100, (True, False)) == (50, 2)
    assert choose_chunks((600,), 256, align=64) == (256,)
    assert choose_chunks((100,), 256, align=64) == (100,)
    assert choose_chunks((600,), 30, align=64) == (30,)


def test_amplitude_never_splits_the_sweep_axis():
    s = ScanSpec.parse("amplitude", {"axes": {"F": {"start": 0, "stop": 1, "num": 30}, "Omega": {"values": [1, 2, 3]}},
                                     "options": {"chunk_points": 1}})
    p = plan(s)
    assert p.chunks == (30, 1) and p.n_chunks == 3


def test_trajectory_plans_over_cases():
    s = ScanSpec.parse("trajectory", {"axes": {"F": {"values": [1, 2, 3]}}, "options": {"chunk_points": 2}})
    p = plan(s)
    assert p.dims == ("case",) and p.n_chunks == 2
