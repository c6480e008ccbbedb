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


def test_check_parts_pool_the_checked_points_by_step_count():
    """Check tasks hold exactly the points the kernels would check, grouped by steps per period
    and cut into whole lockstep blocks; each chunk knows the check tasks of its points."""
    import numpy as np

    import rayduff_kernels as rk

    axes = {"F": {"start": 0, "stop": 3, "num": 40}, "Omega": {"start": 0.8, "stop": 1.4, "num": 30}}
    s = ScanSpec.parse("lyapunov", {"axes": axes, "options": {"chunk_points": 128, "check_fraction": 0.3}})
    p = plan(s)
    F, Om = np.meshgrid(np.linspace(0, 3, 40), np.linspace(0.8, 1.4, 30), indexing="ij")
    sel = rk.check_selection({"F": F, "Omega": Om}, s.scan_options)
    flat = np.concatenate(p.checks)
    assert sorted(flat.tolist()) == np.flatnonzero(sel.reshape(-1)).tolist()
    steps = rk.steps_per_period(Om.reshape(-1), s.scan_options)
    for part in p.checks:
        assert len(np.unique(steps[part])) == 1 and 0 < part.size <= 128  # at most a chunk, whole lockstep blocks
    assert p.n_tasks == p.n_chunks + len(p.checks)
    # chunk -> its check tasks, against a direct walk over the points
    chunk_of = (np.arange(40)[:, None] // p.chunks[0]) * p.grid[1] + (np.arange(30)[None, :] // p.chunks[1])
    for c in range(p.n_chunks):
        want = {p.n_chunks + k for k, part in enumerate(p.checks) if (chunk_of.reshape(-1)[part] == c).any()}
        assert set(p.checks_of(c)) == want
    # a kind without the kernels' check, or check = none, plans no check tasks
    assert not plan(ScanSpec.parse("lyapunov", {"axes": axes, "options": {"check": "none"}})).checks
    assert not plan(ScanSpec.parse("trajectory", {"axes": {"F": {"values": [1, 2, 3]}}})).checks


def test_frequency_maps_chunk_into_whole_lockstep_blocks_per_step_count():
    """With Omega an axis, each chunk's points of one step count fill whole 64-lane blocks
    (counted here from the kernels' steps_per_period, independently of the planner)."""
    import numpy as np

    import rayduff_kernels as rk

    for axes in ({"F": {"start": 0, "stop": 3, "num": 128}, "Omega": {"start": 0.8, "stop": 1.4, "num": 48}},
                 {"Omega": {"start": 0.8, "stop": 1.4, "num": 48}, "F": {"start": 0, "stop": 3, "num": 128}}):
        s = ScanSpec.parse("lyapunov", {"axes": axes})
        p = plan(s)
        omega = np.linspace(0.8, 1.4, 48)
        steps = rk.steps_per_period(omega, s.scan_options)
        assert len(np.unique(steps)) >= 3  # the grid spans several step counts
        for _, block in p:
            n_f = block["F"].stop - block["F"].start
            _, counts = np.unique(steps[block["Omega"]], return_counts=True)
            assert all((n_f * c) % rk.LANES == 0 for c in counts), (block, counts)
            assert n_f * (block["Omega"].stop - block["Omega"].start) <= s.options["chunk_points"]


def test_tasks_run_longest_first_each_chunk_after_its_checks():
    """Plan.order: every task once; chunk tasks by their RK4 steps (points x steps per period,
    counted here from the kernels' steps_per_period), most first; every check task of a chunk
    before the chunk."""
    import numpy as np

    import rayduff_kernels as rk

    axes = {"F": {"start": 0, "stop": 3, "num": 128}, "Omega": {"start": 0.8, "stop": 1.4, "num": 48}}
    s = ScanSpec.parse("lyapunov", {"axes": axes})
    p = plan(s)
    order = p.order
    assert sorted(order) == list(range(p.n_tasks)) and p.checks
    steps = rk.steps_per_period(np.linspace(0.8, 1.4, 48), s.scan_options)
    work = {c: (b["F"].stop - b["F"].start) * int(steps[b["Omega"]].sum()) for c, b in p}
    chunks = [t for t in order if t < p.n_chunks]
    assert [work[c] for c in chunks] == sorted(work.values(), reverse=True)
    assert work[chunks[0]] > work[chunks[-1]]  # the grid's chunks differ in work (low Omega: more steps)
    at = {t: n for n, t in enumerate(order)}
    for c in range(p.n_chunks):
        assert all(at[k] < at[c] for k in p.checks_of(c))
    # without Omega as an axis every chunk of equal size is equal work: task order
    flat = plan(ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0, "stop": 3, "num": 1024}}, "options": {"check": "none"}}))
    assert flat.order == tuple(range(flat.n_tasks))


@pytest.mark.parametrize("axes, want", [
    ({"F": {"start": 0, "stop": 3, "num": 128}, "Omega": {"start": 0.8, "stop": 1.4, "num": 48}}, 768),  # 6144 / 8
    ({"F": {"start": 0, "stop": 3, "num": 40}}, 256),  # small: the floor
    ({"x0": {"start": -2, "stop": 2, "num": 300}, "v0": {"start": -2, "stop": 2, "num": 300}}, 1024),  # large: the cap
    ({"F": {"start": 0, "stop": 3, "num": 4000}}, 500),  # 4000 / 8
])
def test_default_chunk_size_follows_the_grid(axes, want):
    """Without options.chunk_points a job's chunks hold an eighth of its grid, within [256, 1024];
    a given value is kept; the result never depends on it."""
    kind = "basin" if "x0" in axes else "lyapunov"
    s = ScanSpec.parse(kind, {"axes": axes})
    assert s.options["chunk_points"] == want
    assert "chunk_points" not in s.options_request  # stored as given: recomputed the same on every parse
    assert ScanSpec.from_json(s.dumps()).options["chunk_points"] == want
    assert ScanSpec.parse(kind, {"axes": axes, "options": {"chunk_points": 7}}).options["chunk_points"] == 7
    p = plan(s)
    assert max(math.prod(s.stop - s.start for s in b.values()) for _, b in p) <= want


def test_the_benchmark_map_plans_as_eight_chunks_by_default():
    """benchmarks/scaling.py's map: 128 F x 48 Omega in 768-point chunks of whole 64-lane blocks
    (all 128 F values x 6 Omega values), 8 chunks."""
    axes = {"F": {"start": 0, "stop": 3, "num": 128}, "Omega": {"start": 0.8, "stop": 1.4, "num": 48}}
    p = plan(ScanSpec.parse("lyapunov", {"axes": axes}))
    assert p.chunks == (128, 6) and p.n_chunks == 8


def test_a_frequency_map_is_cut_without_slivers():
    """F x Omega: F whole where the budget holds it (a 1000-value F once in 1024 points, a
    10000-value one in 65536), else in equal pieces of whole 64-lane blocks (10 of 1024, not 11
    of 960); a short F (100 values, several Omega values a chunk) still in whole blocks, 64 + 36."""
    def chunks(n: int, points: int) -> tuple[int, ...]:
        axes = {"F": {"start": 0, "stop": 3, "num": n}, "Omega": {"start": 0.8, "stop": 1.4, "num": n}}
        return plan(ScanSpec.parse("lyapunov", {"axes": axes, "options": {"chunk_points": points,
                                                                           "check": "none"}})).chunks

    assert chunks(1000, 1024) == (1000, 1)
    assert chunks(10000, 65536) == (10000, 6)
    assert chunks(10000, 1024) == (1024, 1)
    assert chunks(100, 1024) == (64, 15)
