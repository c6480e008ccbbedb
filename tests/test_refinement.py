"""Refined maps (option ``refine``, issue 17 must-show 1), in process: every task of a job run in
plan order with the worker's own task function, the store read back.

* The lattice rules against brute force (which cells are uniform).
* A kind defined here whose label is a disc in closed form (no kernels): every computed point is
  the closed form, every inferred point too, no point is computed twice, and the result is the
  same however the grid is cut into chunks.
* The Lyapunov map of tests/damping_map.py, whose regime boundary is the straight line
  mu + k1 = 0 (a damping whose sign decides decay, labelled periodic, or growth, labelled
  unsettled): every computed point equals ``rayduff_kernels.simulate`` at that point bit for bit,
  every inferred point lies on the side of the line its label says, and the points computed grow
  like the boundary's length, not the map's area: over 65, 129 and 257 points a side (the coarse
  lattice 9 x 9 each time) the fitted exponent of computed points against resolution is 1 +- 0.15.
"""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest
import xarray as xr

import rayduff_kernels as rk
from rayduff_kernels.validation import InputError

import damping_map as M
from worker import tasks
from worker.grid import coordinates
from worker.registry import register
from worker.kind_support.base import Decider, Kind, Variable
from worker.lattice import LevelStep, lattice, point_levels, strides, uniform_cells, window
from worker.planning import plan
from worker.refinement import COMPUTED, COMPUTED_ATTRS, REFINE_CHECK, REFINE_CHECK_ATTRS, refined
from worker.spec import ScanSpec
from worker.store import JobStore
from worker.template import build_template

pytestmark = pytest.mark.timeout(300)

JOB = "0123456789abcdef0123456789abcdef"


# ---------------------------------------------------------------------- a kind with a closed-form disc
CALLS: list[np.ndarray] = []  # the points every compute_points call was given (this process)


class Disc(Kind):
    """label 1 inside the disc x0**2 + v0**2 < 1, else 0; r the distance from the centre."""

    name = "test_disc"
    title = "disc (refinement tests)"
    description = "a closed-form label over (x0, v0)"
    min_axes = max_axes = 2
    axis_names = ("x0", "v0")
    marker = "label"
    refine_by = (Decider("label"),)

    def variables(self, spec):
        dims = tuple(spec.axes)
        out = [Variable("label", dims, "int8", {"long_name": "inside the disc"}),
               Variable("r", dims, "float64", {"long_name": "distance from the centre", "units": "1"})]
        return out + ([Variable(COMPUTED, dims, "int8", COMPUTED_ATTRS),
                       Variable(REFINE_CHECK, dims, "int8", REFINE_CHECK_ATTRS)] if refined(spec) else [])

    def compute_points(self, spec, indices, should_stop):
        CALLS.append(np.asarray(indices).copy())
        c = coordinates(spec, indices, spec.shape)
        r = np.hypot(c["x0"], c["v0"])
        return {"label": (r < 1.0).astype(np.int8), "r": r}

    def compute_block(self, spec, block, should_stop):
        raise AssertionError("a refined job computes its chunks through compute_points")


@pytest.fixture
def disc_kind():
    """The disc kind, in this process's kind registry for the test only (the registry's other
    users, such as tests/test_worker_store.py's walk over every kind, never see it)."""
    from worker.registry import KINDS

    kind = register(Disc())
    try:
        yield kind
    finally:
        KINDS.pop(kind.name, None)


def run_in_process(spec: ScanSpec, root) -> xr.Dataset:
    """Every task of ``spec``'s job in plan order (what the executor submits, one at a time); the store."""
    shutil.rmtree(root, ignore_errors=True)
    store = JobStore(str(root), JOB)
    store.write_template(build_template(spec, JOB))
    the_plan = plan(spec)
    done: set[int] = set()
    for i in the_plan.order:
        assert set(the_plan.depends_on(i)) <= done, i  # the order runs every task after its dependencies
        rec = tasks.run_chunk({"root": str(root), "job_id": JOB, "spec": spec.dumps(), "chunk": i})
        assert rec["status"] == "done", rec
        done.add(i)
    store.mark_finished("successful", attrs=spec.kind_obj.finished_attrs(spec, store))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(store.zarr_store(read_only=True)).load()


# ---------------------------------------------------------------------- the lattice rules
def test_lattices_are_nested_and_end_at_the_last_index():
    for n in (9, 10, 33, 50):
        prev = None
        for s in strides(4):
            lat = lattice(n, s)
            assert lat[0] == 0 and lat[-1] == n - 1 and np.all(np.diff(lat) <= s) and np.all(np.diff(lat) > 0)
            if prev is not None:
                assert set(prev) <= set(lat)
            prev = lat
        assert np.array_equal(prev, np.arange(n))
        levels = point_levels(n, 4)
        for k, s in enumerate(strides(4)):  # an index's level is the first lattice that holds it
            assert set(np.flatnonzero(levels <= k)) == set(lattice(n, s))


def test_uniform_cells_agree_with_brute_force():
    rng = np.random.default_rng(7)
    regime = rng.integers(0, 2, size=(7, 9)) * (rng.random((7, 9)) < 0.15)
    lle = rng.normal(0.0, 0.01, size=(7, 9))
    lle[rng.random((7, 9)) < 0.1] = np.nan
    tol = 0.02
    got = uniform_cells({"regime": regime, "lle": lle}, {"regime": 0.0, "lle": tol})
    assert got.shape == (6, 8)
    for i in range(6):
        for j in range(8):
            rows, cols = slice(max(0, i - 1), i + 3), slice(max(0, j - 1), j + 3)
            r, e = regime[rows, cols], lle[rows, cols]
            finite = e[np.isfinite(e)]
            same_lle = np.isnan(e).all() or (np.isfinite(e).all() and finite.max() - finite.min() <= tol)
            assert got[i, j] == (r.min() == r.max() and same_lle), (i, j)


def test_a_level_infers_only_inside_uniform_cells_and_computes_its_lattice_elsewhere():
    # one lattice point (stride 4) differs: the 16 cells whose stencils hold it are refined
    n, s = 33, 4
    lat = lattice(n, s)
    values = np.zeros((lat.size, lat.size))
    values[4, 4] = 1.0  # the point (16, 16)
    uniform = uniform_cells({"v": values}, {"v": 0.0})
    step = LevelStep((n, n), ((0, n), (0, n)), s, ((0, n), (0, n)))
    coarse = np.isin(np.arange(n), lat)
    unknown = ~(coarse[:, None] & coarse[None, :])
    compute, infer = step.decide(uniform, unknown)
    assert not (compute & infer).any() and not (compute & ~unknown).any()
    refined_cells = ~uniform
    assert refined_cells.sum() == 16 and refined_cells[2:6, 2:6].all()
    # the refined cells span indices 8 .. 24: the stride-2 points there not yet known are computed
    inside = np.zeros((n, n), bool)
    inside[8:25, 8:25] = True
    fine = (np.arange(n) % 2 == 0)
    assert np.array_equal(compute, unknown & inside & fine[:, None] & fine[None, :])
    assert np.array_equal(infer, unknown & ~inside)  # the others wait for the next level


def test_a_window_holds_every_stencil_of_its_block():
    for n, s, lo, hi in ((100, 8, 40, 60), (100, 8, 0, 10), (100, 8, 90, 100), (37, 4, 30, 37)):
        w0, w1 = window(lo, hi, n, s)
        lat = lattice(n, s)
        for i in range(lo, hi):
            j = np.searchsorted(lat, i, side="right") - 1  # the lattice point at or below i
            # the cells holding i (one, or two when i is a lattice point) and one more cell each side
            below = j - 2 if lat[j] == i else j - 1
            need = lat[max(0, below)], lat[min(lat.size - 1, j + 2)]
            assert w0 <= need[0] and need[1] < w1, (n, s, i)


# ---------------------------------------------------------------------- requests
def test_refine_is_offered_by_maps_and_checked():
    spec = ScanSpec.parse("lyapunov", M.inputs(33, 3))
    assert refined(spec) and spec.options["refine_lle_tol"] == 0.01
    assert not refined(ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 3}}}))
    with pytest.raises(InputError) as one_axis:
        ScanSpec.parse("lyapunov", {"axes": {"F": {"start": 0, "stop": 1, "num": 30}}, "options": {"refine": True}})
    assert one_axis.value.loc == ("options", "refine") and "two axes" in str(one_axis.value)
    with pytest.raises(InputError) as short:
        ScanSpec.parse("basin", {"axes": {"x0": {"start": 0, "stop": 1, "num": 8}, "v0": {"start": 0, "stop": 1, "num": 40}},
                                 "options": {"refine": True}})
    assert short.value.loc == ("options", "refine_levels") and "axis x0 has 8" in str(short.value)
    with pytest.raises(InputError) as nowhere:
        ScanSpec.parse("bifurcation", {"axes": {"F": {"start": 0, "stop": 1, "num": 3}}, "options": {"refine": True}})
    assert nowhere.value.loc == ("options", "refine")


def test_a_refined_plan_is_its_chunks_then_one_task_per_chunk_and_level():
    spec = ScanSpec.parse("lyapunov", M.inputs(41, 3, chunk_points=100))
    p = plan(spec)
    assert not p.checks  # the points computed run the kernels' own check
    assert p.chunks == (9, 9) and p.n_chunks == 25 and p.n_tasks == 3 * 25
    assert [len(level) for level in p.levels] == [25, 25, 25]
    assert p.levels[0] == tuple(range(25)) and p.levels[2] == tuple(range(50, 75))
    for k in (1, 2):
        s = strides(3)[k - 1]
        for c in range(p.n_chunks):
            task = p.levels[k][c]
            block = p.block(c)
            near = set()
            for other in range(p.n_chunks):  # chunks the window touches, found by brute force
                ob = p.block(other)
                if all(window(block[d].start, block[d].stop, n, s)[0] < ob[d].stop
                       and ob[d].start < window(block[d].start, block[d].stop, n, s)[1]
                       for d, n in zip(p.dims, p.shape)):
                    near.add(p.levels[k - 1][other])
            assert set(p.depends_on(task)) == near, (k, c)


# ---------------------------------------------------------------------- the disc
def disc_inputs(n: int, **options) -> dict:
    return {"axes": {"x0": {"start": -1.5, "stop": 1.5, "num": n}, "v0": {"start": -1.3, "stop": 1.7, "num": n}},
            "options": {"refine": True, **options}}


def test_the_disc_is_inferred_right_everywhere_and_only_check_points_are_computed_twice(tmp_path, disc_kind):
    CALLS.clear()
    spec = ScanSpec.parse("test_disc", disc_inputs(200, refine_levels=4, chunk_points=900))
    ds = run_in_process(spec, tmp_path / "a")
    x0, v0 = np.meshgrid(ds.x0.values, ds.v0.values, indexing="ij")
    r = np.hypot(x0, v0)
    flags = ds[COMPUTED].values
    assert set(np.unique(flags)) == {0.0, 1.0}
    np.testing.assert_array_equal(ds["label"].values, (r < 1.0).astype(float))  # computed and inferred alike
    computed = flags == 1
    np.testing.assert_allclose(ds["r"].values[computed], r[computed], rtol=0, atol=0)
    # r (not deciding) is interpolated: bilinear error within a coarse cell's size at r's cusp, small elsewhere
    err = np.abs(ds["r"].values - r)[~computed]
    assert err.max() < 8 * 3.0 / 199 and np.abs(ds["r"].values - r)[~computed & (r > 0.5)].max() < 0.02
    every = np.concatenate(CALLS)
    assert np.unique(every).size == int(computed.sum())
    assert set(every) == set(np.flatnonzero(computed))
    # twice: only a uniform cell's centre, computed as its check by each chunk touching the cell
    # and stored by the chunk holding it (refine_check 1: agreed; a smooth disc has no 2)
    checks = np.flatnonzero(ds["refine_check"].values.ravel() > 0)
    again_ids, counts = np.unique(every, return_counts=True)
    assert set(again_ids[counts > 1]) <= set(checks) and counts.max() <= 5
    assert set(np.unique(ds["refine_check"].values)) == {0, 1}
    assert ds.attrs["refine_check_points"] == checks.size and ds.attrs["refine_check_disagreed"] == 0
    assert computed.sum() < 0.25 * computed.size
    assert ds.attrs["refine_computed_points"] == int(computed.sum())
    assert sum(int(c) for c in ds.attrs["refine_computed_by_level"].strip("[]").split(",")) == int(computed.sum())
    # the same map cut otherwise: the same result, point for point
    again = run_in_process(ScanSpec.parse("test_disc", disc_inputs(200, refine_levels=4, chunk_points=2500)),
                           tmp_path / "b")
    for name in ("label", "r", COMPUTED):
        np.testing.assert_array_equal(again[name].values, ds[name].values, err_msg=name)


# ---------------------------------------------------------------------- must-show 1: a boundary in closed form
#: (points a side, levels, chunk points): the coarse lattice is 9 x 9 at every resolution
RESOLUTIONS = ((65, 4, 1024), (129, 5, 2048), (257, 6, 4096))


@pytest.mark.slow
def test_a_straight_boundary_is_refined_along_its_length_and_computed_exactly(tmp_path):
    counts = []
    for n, levels, chunk in RESOLUTIONS:
        # DESIGN CHOICE: the exponent's tolerance is set above its range over this map, so the
        # regime alone decides: the exponent is linear in mu + k1 here, and at the default 0.01
        # its gradient would (rightly) refine every cell whose stencil spans more than 0.02 of it
        spec = ScanSpec.parse("lyapunov", M.inputs(n, levels, chunk_points=chunk, refine_lle_tol=10.0))
        assert plan(spec).n_chunks >= 4, n  # several chunks: levels read their neighbours' halos
        ds = run_in_process(spec, tmp_path / str(n))
        flags = ds[COMPUTED].values
        assert not np.isnan(flags).any()
        computed, inferred = flags == 1, flags == 0
        # every computed point: the kernels at that point, bit for bit
        ia, ib = np.nonzero(computed)
        direct = rk.simulate({**M.PARAMS, "mu": ds.mu.values[ia], "k1": ds.k1.values[ib]}, spec.scan_options,
                             tangents=2)
        for name in ("lle", "lle2", "lle_stderr", "div_mean", "regime", "period", "escape_time", "resolved"):
            np.testing.assert_array_equal(ds[name].values[computed], direct[name], err_msg=f"{n} {name}")
        # every inferred point on the side of the line its label says (unsettled: the growth side)
        regime = ds["regime"].values
        growth = M.growth_side(ds)
        assert np.array_equal(regime[inferred] == M.GROWTH_LABEL, growth[inferred]), n
        assert set(np.unique(regime[inferred])) == {M.DECAY_LABEL, M.GROWTH_LABEL}
        # ... and its exponent the closed form's (bilinear interpolation of a linear function)
        assert np.abs(ds["lle"].values[inferred] - M.exponent(ds)[inferred]).max() < M.WINDOW_ERROR, n
        assert (ds["resolved"].values[inferred] == -1).all()  # never checked: not presented as computed
        assert ds.attrs["refine_computed_points"] == int(computed.sum())
        assert ds.attrs["refine_computed_fraction"] == pytest.approx(computed.mean())
        counts.append(int(computed.sum()))
    slope = np.polyfit(np.log([n for n, _, _ in RESOLUTIONS]), np.log(counts), 1)[0]
    print(f"computed points {counts} of {[n * n for n, _, _ in RESOLUTIONS]}: exponent {slope:.3f}")
    assert abs(slope - 1.0) <= 0.15, (counts, slope)


# ---------------------------------------------------------------------- presentation
def _texts(fig) -> str:
    parts = [fig._suptitle.get_text() if fig._suptitle else ""]
    for ax in fig.axes:
        parts.append(ax.get_title())
        legend = ax.get_legend()
        if legend is not None:
            parts += [t.get_text() for t in legend.get_texts()] + [legend.get_title().get_text()]
    return "\n".join(parts)


def test_plots_and_findings_say_which_points_were_inferred(tmp_path):
    from worker.figures import figure

    spec = ScanSpec.parse("lyapunov", M.inputs(33, 3, refine_lle_tol=10.0))
    ds = run_in_process(spec, tmp_path / "p")
    n_computed = int((ds[COMPUTED].values == 1).sum())
    share = 100.0 * n_computed / ds[COMPUTED].size
    for kind in ("lyapunov", "basin"):
        fig = figure(ds.assign_attrs(kind=kind))
        text = _texts(fig)
        assert "how each point is known" in text and f"computed ({share:.1f} %)" in text, kind
        assert f"{share:.1f} % of {ds[COMPUTED].size} points computed" in text, kind
    text, _ = spec.kind_obj.findings(ds)
    assert f"{n_computed} computed and {ds[COMPUTED].size - n_computed} inferred" in text
    # while running: the plot of a level done is drawn on its lattice and says so
    view = spec.kind_obj.preview(spec, ds, 1)
    assert dict(view.sizes) == {"mu": 9, "k1": 9} and np.array_equal(view.mu.values, ds.mu.values[::4])
    assert "level 1 of 3: every 4-th point" in _texts(figure(view))
    assert spec.kind_obj.preview(ScanSpec.parse("lyapunov", {"axes": {"F": {"values": [1.0, 2.0]}}}), ds, 1) is None


# ---------------------------------------------------------------------- the executor's ranks and levels
def test_level_tasks_never_outrank_a_coarser_task_still_out_and_levels_are_recorded(tmp_path):
    """With a fake dask client (tests/test_load_priority.py's): the coarse level's chunk tasks go
    out first; once some finish, the level tasks they allow go out ranked after every chunk task
    still out (dask keeps a task's priority), and the ledger's level counts the levels done."""
    from test_load_priority import _FakeClient

    from service.config import Settings
    from service.executor import Executor
    from service.ledger import Ledger

    settings = Settings.from_env({}, data_dir=str(tmp_path))
    ledger = Ledger(settings.ledger_path)
    ex = Executor(settings, ledger)
    ex.client = _FakeClient()
    spec = ScanSpec.parse("lyapunov", M.inputs(41, 3, chunk_points=100, refine_lle_tol=10.0))
    the_plan = plan(spec)
    job_id = "b" * 32
    ledger.create(job_id, "lyapunov", spec.to_json(), the_plan.n_tasks, levels=len(the_plan.levels))
    ledger.transition(job_id, "running")
    ex.store(job_id).write_template(build_template(spec, job_id))
    ex._levels.start(job_id, the_plan.levels, ())  # noqa: SLF001  (what starting the job does)
    ex._submit(job_id, spec, the_plan)  # noqa: SLF001
    first = list(ex.client.submitted)
    assert {int(f.key.rsplit("-", 1)[1]) for f in first} == set(the_plan.levels[0])  # level 1 waits for them
    # every chunk task but the last in the plan's order finishes
    last = the_plan.order[the_plan.n_chunks - 1]
    finished = [f for f in first if int(f.key.rsplit("-", 1)[1]) != last]
    for f in finished:
        f.status = "finished"
    ex._tasks_done(finished)  # noqa: SLF001
    assert ledger.get(job_id).level == 0  # the coarse level is not whole yet
    later = ex.client.submitted[len(first):]
    waiting = next(f for f in first if int(f.key.rsplit("-", 1)[1]) == last)
    assert later and all(int(f.key.rsplit("-", 1)[1]) in the_plan.levels[1] for f in later)
    assert all(f.priority < waiting.priority for f in later)  # ranked after the chunk still out
    waiting.status = "finished"
    ex._tasks_done([waiting])  # noqa: SLF001
    assert ledger.get(job_id).level == 1  # the coarse level done: its map is whole
    while ledger.get(job_id).status == "running":
        out = [f for f in ex.client.submitted if f.status == "pending"]
        assert out
        for f in out:
            f.status = "finished"
        ex._tasks_done(out)  # noqa: SLF001
    job = ledger.get(job_id)
    assert job.status == "successful" and job.level == job.levels == 3


# ---------------------------------------------------------------------- islands: the check sample
#: Small islands of label 1 (radius 0.03: a few grid points, inside one coarse cell) at seeded
#: random places of the window: the corners and neighbours of most cells holding one agree (0),
#: so only the check sample can find them.
ISLANDS = np.random.default_rng(25).uniform(-1.4, 1.4, size=(60, 2))
ISLAND_R = 0.03


def island_label(x0, v0):
    d = np.min(np.hypot(np.asarray(x0)[..., None] - ISLANDS[:, 0], np.asarray(v0)[..., None] - ISLANDS[:, 1]), axis=-1)
    return (d < ISLAND_R).astype(np.int8)


class Islands(Disc):
    """label 1 on small islands (:data:`ISLANDS`), else 0; r unused."""

    name = "test_islands"

    def compute_points(self, spec, indices, should_stop):
        c = coordinates(spec, indices, spec.shape)
        return {"label": island_label(c["x0"], c["v0"]), "r": np.hypot(c["x0"], c["v0"])}


@pytest.fixture
def islands_kind():
    from worker.registry import KINDS

    kind = register(Islands())
    try:
        yield kind
    finally:
        KINDS.pop(kind.name, None)


def test_the_check_sample_finds_islands_the_corners_miss(tmp_path, islands_kind):
    """The same islands map refined with and without the check: every label is right or wrong
    against the closed form; the check makes fewer wrong, its disagreeing centres are exactly
    check points whose label differs from their cell's corners (the closed form again), and the
    job's attributes count them."""
    inputs = {"axes": {"x0": {"start": -1.5, "stop": 1.5, "num": 161}, "v0": {"start": -1.5, "stop": 1.5, "num": 161}},
              "options": {"refine": True, "refine_levels": 4, "chunk_points": 1600}}
    truth = None
    wrong = {}
    for check in (False, True):
        inputs["options"]["refine_check"] = check
        ds = run_in_process(ScanSpec.parse("test_islands", inputs), tmp_path / str(check))
        if truth is None:
            X, V = np.meshgrid(ds.x0.values, ds.v0.values, indexing="ij")
            truth = island_label(X, V)
        inferred = ds[COMPUTED].values == 0
        wrong[check] = int((ds["label"].values != truth)[inferred].sum())
        np.testing.assert_array_equal(ds["label"].values[~inferred], truth[~inferred])  # computed: exact
        flags = ds[REFINE_CHECK].values
        if check:
            bad = flags == 2
            assert bad.any() and ds.attrs["refine_check_disagreed"] == int(bad.sum())
            assert ds.attrs["refine_check_points"] == int((flags > 0).sum())
            assert ds.attrs["refine_check_disagreement"] == pytest.approx(bad.sum() / (flags > 0).sum())
            assert np.all(truth[bad] == 1)  # an island's point in a cell whose corners all read 0
            assert not inferred[flags > 0].any()  # a check point is stored as computed
        else:
            assert not (flags > 0).any() and "refine_check_points" not in ds.attrs or ds.attrs["refine_check_points"] == 0
    assert wrong[True] < wrong[False], wrong


def test_a_max_cell_infers_only_small_cells_and_misses_fewer_islands(tmp_path, islands_kind):
    """Option refine_max_cell 2 on the islands map (a kind without a default limit): every point of
    the 2-step lattice is computed, and fewer inferred labels are wrong against the closed form
    than with cells of up to 8 steps inferred (the centre check on in both)."""
    inputs = {"axes": {"x0": {"start": -1.5, "stop": 1.5, "num": 161}, "v0": {"start": -1.5, "stop": 1.5, "num": 161}},
              "options": {"refine": True, "refine_levels": 4, "chunk_points": 1600}}
    wrong = {}
    for limit in (0, 2):
        inputs["options"]["refine_max_cell"] = limit
        ds = run_in_process(ScanSpec.parse("test_islands", inputs), tmp_path / str(limit))
        X, V = np.meshgrid(ds.x0.values, ds.v0.values, indexing="ij")
        inferred = ds[COMPUTED].values == 0
        wrong[limit] = int((ds["label"].values != island_label(X, V))[inferred].sum())
        if limit:
            on2 = np.zeros(inferred.shape, dtype=bool)
            on2[::2, ::2] = True
            on2[-1, ::2] = on2[::2, -1] = True
            assert not inferred[on2].any() and inferred.any()
    assert wrong[2] < wrong[0], wrong
