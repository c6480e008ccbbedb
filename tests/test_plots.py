"""Plots from small synthetic datasets shaped exactly as docs/architecture.md's table.

The same checks run on real jobs in tests/test_plots_live.py; these need no server and no
kernels, and pin the figure layout: panels, labels from long_name/units, escaped marks,
colour-map centring, line styles.
"""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import xarray as xr
from matplotlib.colors import ListedColormap

from worker.kind_support import plotting as plots
from worker.figures import figure, render

REGIME = {"flag_values": [0, 1, 2, 3], "flag_meanings": "escaped periodic quasiperiodic chaotic"}
RESOLVED = {"flag_values": [-1, 0, 1], "flag_meanings": "not_checked disagrees agrees"}
FIXED = {"eps": 1.0, "mu": 1e-4, "beta": 0.05, "k1": 0.05, "k2": 0.05, "gamma": 1.0, "alpha": 0.3,
         "lambda": 1.0, "F": 1.0, "Omega": 1.0, "x0": 1.0, "v0": 1.0}


def _attrs(kind, axes):
    attrs = {k: v for k, v in FIXED.items() if k not in axes}
    attrs.update(kind=kind, job_id="test-job", Conventions="CF-1.10", request=json.dumps({}))
    return attrs


def _axis(name, values, long_name=None):
    return xr.DataArray(np.asarray(values, float), dims=(name,),
                        attrs={"long_name": long_name or f"parameter {name}", "units": "1"})


LLE_ATTRS = {"long_name": "largest Lyapunov exponent", "units": "1"}


def _regime_vars(shape, dims, rng, escaped=None):
    regime = rng.integers(1, 4, size=shape).astype(np.int8)
    lle = rng.normal(0, 0.05, size=shape)
    if escaped is not None:
        regime[escaped] = 0
        lle[escaped] = np.nan
    esc_t = np.where(regime == 0, 12.5, np.nan)
    return {
        "lle": (dims, lle, LLE_ATTRS),
        "lle2": (dims, lle - 0.1, {"long_name": "second Lyapunov exponent", "units": "1"}),
        "lle_stderr": (dims, np.abs(lle) * 0.1 + 1e-3, {"long_name": "standard error of lle", "units": "1"}),
        "div_mean": (dims, np.full(shape, -0.1), {"long_name": "mean divergence", "units": "1"}),
        "regime": (dims, regime, {"long_name": "regime", **REGIME}),
        "period": (dims, np.where(regime == 1, 1, 0).astype(np.int16), {"long_name": "period", "units": "1"}),
        "escape_time": (dims, esc_t, {"long_name": "escape time", "units": "1"}),
        "resolved": (dims, np.ones(shape, np.int8), {"long_name": "resolution check", **RESOLVED}),
    }


def make_bifurcation(n=40, samples=20):
    rng = np.random.default_rng(0)
    F = _axis("F", np.linspace(0, 30, n), "external forcing amplitude F")
    escaped = np.zeros(n, bool)
    escaped[-5:] = True
    x = rng.normal(size=(n, samples))
    x[escaped] = np.nan
    vars_ = _regime_vars((n,), ("F",), rng, escaped)
    ds = xr.Dataset(
        {
            "x": (("F", "sample"), x, {"long_name": "stroboscopic displacement x(nT)", "units": "1"}),
            "v": (("F", "sample"), x * 2, {"long_name": "stroboscopic velocity x'(nT)", "units": "1"}),
            **{k: vars_[k] for k in ("lle", "regime", "period", "escape_time", "resolved")},
        },
        coords={"F": F},
        attrs=_attrs("bifurcation", ["F"]),
    )
    return ds


def make_lyapunov(two_d=True, n=12, m=10):
    rng = np.random.default_rng(1)
    if two_d:
        coords = {"F": _axis("F", np.linspace(0, 30, n), "external forcing amplitude F"),
                  "alpha": _axis("alpha", np.linspace(0, 1, m), "parametric excitation amplitude alpha")}
        shape, dims = (n, m), ("F", "alpha")
        escaped = np.zeros(shape, bool)
        escaped[-2:, -2:] = True
    else:
        coords = {"F": _axis("F", np.linspace(0, 30, n), "external forcing amplitude F")}
        shape, dims = (n,), ("F",)
        escaped = np.zeros(shape, bool)
        escaped[-1] = True
    ds = xr.Dataset(_regime_vars(shape, dims, rng, escaped), coords=coords, attrs=_attrs("lyapunov", list(dims)))
    ds["lle"][0] = 0.2 if not two_d else ds["lle"][0]
    return ds


def make_basin(n=15, m=12):
    rng = np.random.default_rng(2)
    coords = {"x0": _axis("x0", np.linspace(-3, 3, n), "initial displacement x(0)"),
              "v0": _axis("v0", np.linspace(-3, 3, m), "initial velocity x'(0)")}
    escaped = np.zeros((n, m), bool)
    escaped[0, :] = True
    ds = xr.Dataset(_regime_vars((n, m), ("x0", "v0"), rng, escaped), coords=coords,
                    attrs=_attrs("basin", ["x0", "v0"]))
    return ds


def make_amplitude(n=50, family=(0.5, 1.0)):
    F = _axis("F", np.linspace(0, 5, n), "external forcing amplitude F")
    fam = _axis("gamma", list(family), "linear stiffness gamma")
    nb, nr = 3, 5
    A = np.full((n, len(family), nb), np.nan)
    stable = np.zeros((n, len(family), nb), bool)
    for j in range(len(family)):
        A[:, j, 0] = np.linspace(0, 2, n) * (j + 1)
        stable[:, j, 0] = True
        A[n // 3: 2 * n // 3, j, 1] = 1.0 + j
        A[n // 3: 2 * n // 3, j, 2] = 2.0 + j
        stable[n // 3: 2 * n // 3, j, 2] = True
    paper = np.full((n, len(family), nr), np.nan)
    paper[:, :, 0] = A[:, :, 0] * 1.1
    dims = ("F", "gamma")
    ds = xr.Dataset(
        {
            "A": (dims + ("branch",), A, {"long_name": "harmonic amplitude A", "units": "1"}),
            "xi": (dims + ("branch",), A * 0.01, {"long_name": "constant shift xi", "units": "1"}),
            "phase": (dims + ("branch",), A * 0, {"long_name": "phase", "units": "rad"}),
            "stable": (dims + ("branch",), stable, {"long_name": "linearly stable"}),
            "sweep_up_A": (dims, A[:, :, 0] * 0.98, {"long_name": "simulated amplitude, sweep up", "units": "1"}),
            "sweep_up_xi": (dims, A[:, :, 0] * 0.0, {"long_name": "simulated shift, sweep up", "units": "1"}),
            "sweep_down_A": (dims, A[:, :, 0] * 1.02, {"long_name": "simulated amplitude, sweep down", "units": "1"}),
            "sweep_down_xi": (dims, A[:, :, 0] * 0.0, {"long_name": "simulated shift, sweep down", "units": "1"}),
            "sweep_up_escaped": (dims, np.zeros((n, len(family)), bool), {"long_name": "upward sweep escaped"}),
            "sweep_down_escaped": (dims, np.arange(n * len(family)).reshape(n, -1) > n * len(family) - 4,
                                   {"long_name": "downward sweep escaped"}),
            "paper_A": (dims + ("root",), paper, {"long_name": "roots of the paper's Eq. 8", "units": "1"}),
        },
        coords={"F": F, "gamma": fam},
        attrs=_attrs("amplitude", ["F", "gamma"]),
    )
    return ds


def make_trajectory(ncase=3, nt=400, ns=20):
    t = np.linspace(0, 60, nt)
    Fv = np.array([5.0, 10.0, 15.0][:ncase])
    x = np.cos(t)[None, :] * Fv[:, None] / 5
    v = -np.sin(t)[None, :] * Fv[:, None] / 5
    ds = xr.Dataset(
        {
            "t": (("time",), t, {"long_name": "time", "units": "1"}),
            "x": (("case", "time"), x, {"long_name": "displacement x", "units": "1"}),
            "v": (("case", "time"), v, {"long_name": "velocity x'", "units": "1"}),
            "x_strobe": (("case", "strobe"), x[:, :ns], {"long_name": "stroboscopic x(nT)", "units": "1"}),
            "v_strobe": (("case", "strobe"), v[:, :ns], {"long_name": "stroboscopic v(nT)", "units": "1"}),
        },
        coords={"F": ("case", Fv, {"long_name": "external forcing amplitude F", "units": "1"})},
        attrs=_attrs("trajectory", ["F"]),
    )
    return ds


# ----------------------------------------------------------------------------- shared checks


def check_png(png: bytes, min_w=400, min_h=250):
    """A PNG of sensible size that is not blank (many distinct colours, not one flat field)."""
    from matplotlib.image import imread

    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    img = imread(io.BytesIO(png))
    h, w = img.shape[:2]
    assert w >= min_w and h >= min_h, (w, h)
    rgb = img[..., :3].reshape(-1, 3)
    non_white = np.mean(np.any(rgb < 0.95, axis=1))
    assert non_white > 0.02, f"image nearly blank ({non_white:.3%} non-white)"
    assert len(np.unique((rgb * 255).astype(np.uint8), axis=0)) > 8
    return w, h


def data_axes(fig):
    """The figure's plotting axes (colour bars excluded)."""
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def colorbars(fig):
    return [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]


def check_bifurcation_figure(fig, ds):
    axes = data_axes(fig)
    assert len(axes) == 2 * max(1, int(np.prod([ds.sizes[d] for d in ds["x"].dims[1:-1]] or [1])))
    top, bottom = axes[0], axes[1]
    assert top.get_shared_x_axes().joined(top, bottom), "LLE panel must share the parameter axis"
    main = ds["x"].dims[0]
    assert ds[main].attrs["long_name"] in bottom.get_xlabel()
    assert ds["x"].attrs["long_name"] in top.get_ylabel().replace("\n", " ")
    assert ds["lle"].attrs["long_name"] in bottom.get_ylabel().replace("\n", " ")
    assert top.get_ylim()[0] < top.get_ylim()[1]
    n_esc = int((ds["regime"].values == 0).sum())
    if n_esc:
        marked = [ln for ln in top.get_lines() if (ln.get_label() or "").startswith("escaped")]
        assert marked and len(marked[0].get_xdata()) == n_esc, "escaped values must be marked"


def check_lyapunov_figure(fig, ds):
    axes = data_axes(fig)
    assert len(axes) == 1
    ax = axes[0]
    if ds["lle"].ndim == 2:
        cbs = colorbars(fig)
        assert len(cbs) == 1
        mesh = ax.collections[0]
        assert mesh.cmap.name == plots.LLE_CMAP
        lo, hi = mesh.norm.vmin, mesh.norm.vmax
        assert lo == pytest.approx(-hi), "diverging colour map must be centred at zero"
        assert ds["lle"].attrs["long_name"] in cbs[0].get_ylabel()
        ydim, xdim = ds["lle"].dims
        assert ds[xdim].attrs["long_name"] in ax.get_xlabel()
        assert ds[ydim].attrs["long_name"] in ax.get_ylabel()
    else:
        (dim,) = ds["lle"].dims
        assert ds[dim].attrs["long_name"] in ax.get_xlabel()
        assert ds["lle"].attrs["long_name"] in ax.get_ylabel()
        assert any(len(ln.get_xdata()) == ds.sizes[dim] for ln in ax.get_lines())


def check_attractor_panel(ax, ds):
    """The basins by attractor: titled with the count, a legend entry per catalogued attractor."""
    found = int(ds["attractors_found"])
    assert ax.get_title().startswith(f"attractors ({found})")
    names = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len([n for n in names if n.startswith("A")]) == min(found, len(plots.ATTRACTOR_COLOURS))
    assert any(n.startswith("escaped") for n in names)


def check_basin_figure(fig, ds):
    axes = data_axes(fig)
    if "attractors_found" in ds:  # a labelled basin: its attractors first
        check_attractor_panel(axes[0], ds)
        axes = axes[1:]
    escaped = bool((ds["regime"].values == 0).any())
    assert len(axes) == (3 if escaped else 2), "classes beside the exponent (and the escape time if any escaped)"
    left, right = axes[:2]
    mesh = left.collections[0]
    assert isinstance(mesh.cmap, ListedColormap) and mesh.cmap.N == 3
    names = [t.get_text() for t in left.get_legend().get_texts()]
    assert [n.split(" ")[0] for n in names] == ["regular", "chaotic", "escaped"]
    rmesh = right.collections[0]
    assert rmesh.norm.vmin == pytest.approx(-rmesh.norm.vmax)
    assert ds["x0"].attrs["long_name"] in left.get_xlabel() + left.get_ylabel()
    assert ds["v0"].attrs["long_name"] in left.get_xlabel() + left.get_ylabel()
    assert ds["lle"].attrs["long_name"] in colorbars(fig)[0].get_ylabel()
    if escaped:
        assert "forcing periods" in colorbars(fig)[1].get_ylabel()


def check_amplitude_figure(fig, ds):
    axes = data_axes(fig)
    assert len(axes) == 1
    ax = axes[0]
    main = [d for d in ds["A"].dims if d != "branch"][0]
    assert ds[main].attrs["long_name"] in ax.get_xlabel()
    assert ds["A"].attrs["long_name"] in ax.get_ylabel()
    styles = {ln.get_linestyle() for ln in ax.get_lines() if len(ln.get_xdata()) > 1 and ln.get_marker() in ("None", "", None)}
    flag = np.asarray(ds["stable"].values, dtype=float)  # bool, int8 0/1 or (decoded) float with NaN
    stable = (flag == 1) & np.isfinite(ds["A"].values)
    unstable = (flag == 0) & np.isfinite(ds["A"].values)
    if stable.any():
        assert "-" in styles
    if unstable.any():
        assert "--" in styles
    markers = {ln.get_marker() for ln in ax.get_lines()}
    if "sweep_up_A" in ds and np.isfinite(ds["sweep_up_A"].values).any():
        assert "^" in markers
    if "sweep_down_A" in ds and np.isfinite(ds["sweep_down_A"].values).any():
        assert "v" in markers
    if "paper_A" in ds and np.isfinite(ds["paper_A"].values).any():
        assert "x" in markers
    legends = [a for a in ax.get_children() if type(a).__name__ == "Legend"]
    texts = [t.get_text() for leg in legends for t in leg.get_texts()]
    assert "harmonic balance, stable" in texts
    n_esc = sum(int((np.asarray(ds[v].values, dtype=float) == 1).sum())
                for v in ("sweep_up_escaped", "sweep_down_escaped") if v in ds)
    if n_esc:
        assert any(t.startswith("sweep escaped") for t in texts), texts


def check_trajectory_figure(fig, ds):
    axes = data_axes(fig)
    assert len(axes) == ds.sizes["case"]
    for ax in axes:
        lines = ax.get_lines()
        assert len(lines) >= 2
        strobe = lines[-1]
        assert strobe.get_marker() == "o" and strobe.get_zorder() > lines[0].get_zorder(), "strobe points on top"
        assert ds["x"].attrs["long_name"] in ax.get_xlabel()
        assert ds["v"].attrs["long_name"] in ax.get_ylabel()


CHECKS = {
    "bifurcation": check_bifurcation_figure,
    "lyapunov": check_lyapunov_figure,
    "basin": check_basin_figure,
    "amplitude": check_amplitude_figure,
    "trajectory": check_trajectory_figure,
}


def check_plot(ds):
    """Figure structure and rendered PNG for ``ds`` (any kind)."""
    fig = figure(ds)
    CHECKS[ds.attrs["kind"]](fig, ds)
    return check_png(render(ds))


# ----------------------------------------------------------------------------- tests


@pytest.mark.parametrize(
    "ds",
    [make_bifurcation(), make_lyapunov(True), make_lyapunov(False), make_basin(), make_amplitude(), make_trajectory()],
    ids=["bifurcation", "lyapunov2d", "lyapunov1d", "basin", "amplitude", "trajectory"],
)
def test_synthetic_plot(ds):
    check_plot(ds)


def test_amplitude_without_family():
    ds = make_amplitude(family=(1.0,)).isel(gamma=0, drop=True)
    check_plot(ds)


def test_bifurcation_escaped_marked_not_missing():
    ds = make_bifurcation()
    fig = figure(ds)
    top, bottom = data_axes(fig)
    esc = [ln for ln in top.get_lines() if ln.get_label().startswith("escaped")]
    assert esc, "escaped values must appear on the plot"
    np.testing.assert_allclose(esc[0].get_xdata(), ds["F"].values[ds["regime"].values == 0])
    assert "escaped (5)" in [t.get_text() for t in top.get_legend().get_texts()]


def test_amplitude_flags_as_a_running_store_reads_them():
    """The 0/1 flags as xarray decodes a store (int8 with a fill value -> float, NaN where a
    chunk is not written yet): a missing flag is neither stable nor escaped."""
    ds = make_amplitude()
    for name in ("stable", "sweep_up_escaped", "sweep_down_escaped"):
        ds[name] = ds[name].astype(np.float32)
    missing = {"gamma": 1}  # the second curve's chunk: not computed yet
    for name in ds.data_vars:
        ds[name][missing] = np.nan
    fig = figure(ds)
    check_amplitude_figure(fig, ds)
    texts = [t.get_text() for a in data_axes(fig) for leg in [a.get_legend()] if leg for t in leg.get_texts()]
    texts += [t.get_text() for a in data_axes(fig) for c in a.get_children() if type(c).__name__ == "Legend"
              for t in c.get_texts()]
    n_down = int(np.sum(ds["sweep_down_escaped"].isel(gamma=0).values == 1))
    assert n_down > 0 and f"sweep escaped (down {n_down})" in texts, texts
    check_png(render(ds))


def test_all_escaped_and_all_nan_do_not_crash():
    ds = make_bifurcation()
    ds["regime"][:] = 0
    ds["x"][:] = np.nan
    ds["lle"][:] = np.nan
    check_png(render(ds))
    b = make_basin()
    b["regime"][:] = 0
    b["lle"][:] = np.nan
    render(b)


def test_unknown_kind():
    ds = make_basin()
    ds.attrs["kind"] = "nope"
    with pytest.raises(ValueError, match="'kind'"):
        render(ds)


def test_labels_fall_back_to_names():
    da = xr.DataArray([1.0], dims=("q",), name="q")
    assert plots.label(da) == "q"
    da.attrs.update(long_name="thing", units="s")
    assert plots.label(da) == "thing [s]"


def make_labelled_basin(n=15, m=12):
    """A basin with an attractor catalogue as the merge stage writes it: A0 (period 1) on the
    left, A1 (period 2) on the right, the first row escaped, three points flagged sensitive."""
    ds = make_basin(n, m)
    ids = np.where(np.arange(n)[:, None] < n // 2, 0, 1) * np.ones((1, m), dtype=np.int32)
    ids[0, :] = -1
    sensitive = np.zeros((n, m), np.int8)
    sensitive[[3, 7, 9], [2, 5, 8]] = 1
    grid = ("x0", "v0")
    cat = ("attractor_id",)
    f = np.array([np.mean(ids == a) for a in (0, 1, 2, 3)])
    f[2:] = np.nan  # padded entries
    robust = np.array([np.mean(ids[sensitive == 0] == a) for a in (0, 1)] + [np.nan] * 2)
    ds = ds.assign({
        "attractor": (grid, ids, {"long_name": "attractor reached"}),
        "sensitive": (grid, sensitive, {"long_name": "final-state sensitivity"}),
        "attractor_kind": (cat, np.array([1, 1, -128, -128], np.int8)),
        "attractor_period": (cat, np.array([1, 2, -1, -1], np.int16)),
        "attractor_x": (cat + ("attractor_point",), np.array([[-1.0, np.nan], [0.5, 0.7], [np.nan] * 2, [np.nan] * 2])),
        "attractor_v": (cat + ("attractor_point",), np.array([[0.2, np.nan], [0.1, -0.1], [np.nan] * 2, [np.nan] * 2])),
        "attractor_lle": (cat, np.array([-0.05, -0.02, np.nan, np.nan])),
        "attractor_fraction": (cat, f),
        "attractor_fraction_stderr": (cat, np.sqrt(f * (1 - f) / ids.size)),
        "attractor_fraction_robust": (cat, robust),
        "attractor_fraction_robust_stderr": (cat, np.sqrt(robust * (1 - robust) / (ids.size - 3))),
        "attractors_found": ((), np.int32(2)),
        "escaped_fraction": ((), np.mean(ids == -1)), "escaped_fraction_stderr": ((), 0.01),
        "unsettled_fraction": ((), 0.0), "unsettled_fraction_stderr": ((), 0.0),
        "sensitive_fraction": ((), 3 / ids.size), "sensitive_fraction_stderr": ((), 0.01),
        "basin_entropy": ((), 0.1), "boundary_basin_entropy": ((), 0.5),
        "uncertainty_exponent": ((), np.nan), "uncertainty_exponent_stderr": ((), np.nan),
    })
    ds["regime"].values[ids == -1] = 0
    return ds


def test_basin_coloured_by_attractor_with_the_catalogues_legend_and_sensitive_points():
    from worker.registry import get_kind

    ds = make_labelled_basin()
    fig = figure(ds)
    axes = data_axes(fig)
    left = axes[0]
    assert len(axes) == 4  # attractors, regime classes, exponent, escape time
    check_basin_figure(fig, ds)
    ids = ds["attractor"].values
    texts = [t.get_text() for t in left.get_legend().get_texts()]
    n = ids.size
    for a, name in ((0, "A0: period 1"), (1, "A1: period 2")):
        f = np.mean(ids == a)
        want = f"{name}, {100 * f:.1f} ± {100 * np.sqrt(f * (1 - f) / n):.1f} %"
        assert want in texts, texts
    assert any(t.startswith("escaped") for t in texts) and any(t.startswith("sensitive") for t in texts)
    # one colour per class on the map: each attractor's cells its own colour
    mesh = left.collections[0]
    cols = mesh.cmap(mesh.norm(np.ma.getdata(mesh.get_array()).reshape(-1)))
    flat_ids = ids.T.ravel()  # pcolormesh over (v0, x0)
    for a in (0, 1, -1):
        assert len({tuple(c) for c in cols[flat_ids == a]}) == 1
    assert len({tuple(cols[flat_ids == a][0]) for a in (0, 1, -1)}) == 3
    # the sensitive points, exactly
    dots = [ln for ln in left.get_lines() if ln.get_marker() == "."]
    assert len(dots) == 1
    xs, ys = ds["x0"].values, ds["v0"].values
    got = sorted(zip(dots[0].get_xdata(), dots[0].get_ydata()))
    assert got == sorted((xs[i], ys[j]) for i, j in zip(*np.nonzero(ds["sensitive"].values == 1)))
    text, _ = get_kind("basin").findings(ds)
    assert "The basin holds 2 bounded attractors" in text and "A1: period 2" in text
    check_png(render(ds))
