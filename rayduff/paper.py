"""``rayduff paper -o DIR [--quick]``: every figure of the paper, through the service.

Miwadinou, Monwanou, Aïnamon, Chabi Orou, *Regular and chaotic behaviors of modified
Rayleigh–Duffing oscillator* (``shared/paper/rayleigh-duffing.tex``): Figs. 1–6 amplitude and
frequency responses (harmonic balance, the simulated up/down sweep and the paper's printed
polynomial), Figs. 7–9 bifurcation diagrams with the largest Lyapunov exponent, Figs. 10–12
phase portraits, Figs. 13–15 basins of chaoticity.

Each panel is one job submitted over HTTP (:class:`rayduff.Client`); its PNG is the server's
``/jobs/{id}/plot.png`` and its findings are its kind's (``Kind.findings``, the code the
service's plots live beside), computed here from the dataset read over HTTP. Each amplitude
panel (Figs. 1-6) gets a second job once its own is done: a ``continuation`` of the true
period-1 orbits seeded from its harmonic-balance solutions at the first value of its axis
(every solution there, for every family value), drawn over it (``plot.png?overlay=``) and
compared with harmonic balance in its findings (the amplitude kind's, with the overlay).
The index (``index.md``) lists figure → job → parameters → what the paper says → what we chose
where the paper is silent → what we find, and says plainly where we disagree with the paper.

``--quick`` shrinks every grid and integration window so the whole set runs in a test; the
findings printed then are about the quick run and not to be quoted. With ``only`` (``--only``)
the panels not run keep their entries of an earlier run in the same folder (its ``jobs.json``
and ``index.md``), so part of the set can be regenerated.
"""

from __future__ import annotations

import json
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from worker.status import TERMINAL

from .client import Client
from .errors import ProblemError

__all__ = ["PANELS", "panels", "run", "Panel"]

# ----------------------------------------------------------------------------- parameter sets
#: eps is never stated in the paper; we take eps = 1 everywhere (the damping coefficients then
#: enter as printed).
EPS = 1.0
#: Fig. 1 caption (gamma is the varied parameter).
FIG1 = {"eps": EPS, "alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.5, "lambda": 1.0, "Omega": 1.0}
#: Fig. 4 caption; Figs. 5 and 6 say "the parameters of Fig. 6", which we read as Fig. 4's.
FIG4 = {"eps": EPS, "alpha": 0.0, "beta": 0.5, "k1": 0.5, "k2": 0.5, "mu": 0.25, "lambda": 1.0, "gamma": 1.0, "F": 0.65}
#: Figs. 7–9 captions.
FIG7 = {"eps": EPS, "alpha": 0.3, "beta": 0.05, "k1": 0.05, "k2": 0.05, "mu": 1e-4, "lambda": 1.0, "gamma": 1.0, "Omega": 1.0}
FIG8 = {**FIG7, "Omega": 1.0 / 3.0}
FIG9 = {**FIG7, "beta": 0.5, "k1": 0.5, "k2": 0.5, "Omega": 3.0}
X0V0 = {"x0": 1.0, "v0": 1.0}  # Section 4: (x0, v0) = (1, 1)
#: Where the simulated amplitude sweeps start (Section 3 is analytic and states none): at rest.
#: From (1, 1) most sweeps escape at once at the Fig. 1 and Fig. 4 parameters: with mu > 0 the
#: Rayleigh term eps*mu*(1 - x'^2)*x' pumps energy in wherever |x'| > 1.
REST = {"x0": 0.0, "v0": 0.0}


@dataclass
class Panel:
    """One job: a figure panel of the paper."""

    key: str            # file stem, e.g. "fig03b"
    figure: int
    title: str
    kind: str
    params: dict
    axes: dict
    options: dict
    paper: str          # what the paper says (caption and text)
    chosen: str = ""    # what the paper leaves unstated and we chose
    full_options: dict = field(default_factory=dict)
    quick_axes: dict | None = None
    quick_options: dict = field(default_factory=dict)
    #: the kind of a second job drawn over this one (an amplitude panel: "continuation")
    overlay: str | None = None


def _fmt(v) -> str:
    if isinstance(v, float):
        if abs(v - 1 / 3) < 1e-12:
            return "1/3"
        return f"{v:g}"
    return str(v)


def _rng(start, stop, num):
    return {"start": start, "stop": stop, "num": num}


def _vals(*v):
    return {"values": [float(x) for x in v]}


# integration windows (forcing periods) of the simulations
_SIM_FULL = {"transient_periods": 300, "periods": 300}
_SIM_QUICK = {"transient_periods": 30, "periods": 30, "check": "none"}
_AMP_QUICK = {"sweep_transient_periods": 20, "sweep_average_periods": 5, "hb_steps_per_period": 64}


def panels() -> list[Panel]:
    """Every panel of the paper's figures, in order."""
    out: list[Panel] = []
    f_axis = _rng(0.0, 3.0, 151)
    f_quick = _rng(0.0, 3.0, 13)
    om_axis = _rng(0.1, 3.0, 146)
    om_quick = _rng(0.1, 3.0, 13)
    sweep_text = ("The simulated sweep starts from rest, (x0, v0) = (0, 0) (the paper simulates no sweep; from its "
                  "Section 4 initial state (1, 1) most sweeps escape at once, because with mu > 0 the Rayleigh term "
                  "pumps energy in wherever |x'| > 1), and integrates 200 periods per value before measuring over 50, "
                  "each value starting from the previous one's final state. Stability of each harmonic-balance "
                  "branch from the Floquet multipliers of the shooting orbit.")
    amp_chosen = "eps = 1 (unstated). F from 0 to 3 (range unstated). " + sweep_text
    # Fig. 1: gamma
    out.append(Panel(
        "fig01", 1, "Effect of gamma on the amplitude-response curves", "amplitude",
        {**FIG1, **REST}, {"F": f_axis, "gamma": _vals(-1, 1)}, {},
        "Caption: alpha=0, beta=k1=k2=mu=0.5, lambda=1, Omega=1. Text: hysteresis and jump appear for "
        "gamma=-1 and disappear for gamma=1.",
        amp_chosen + " gamma in {-1, 1} (the two values the text names).",
        quick_axes={"F": f_quick, "gamma": _vals(-1, 1)}, quick_options=_AMP_QUICK))
    # Fig. 2: Omega, gamma=-1
    out.append(Panel(
        "fig02", 2, "Effect of Omega on the amplitude-response curves (gamma = -1)", "amplitude",
        {**{k: v for k, v in FIG1.items() if k != "Omega"}, "gamma": -1.0, **REST},
        {"F": f_axis, "Omega": _vals(0.5, 1.0, 1.5, 2.0)}, {},
        "Caption: gamma=-1 and the parameters of Fig. 1. Text: the hysteresis disappears as Omega increases.",
        amp_chosen + " Omega in {0.5, 1, 1.5, 2} (values unstated).",
        quick_axes={"F": f_quick, "Omega": _vals(0.5, 2.0)}, quick_options=_AMP_QUICK))
    # Fig. 3 (a)-(f): mu, k2, k1, beta, lambda, alpha at Omega=1, Fig. 1 parameters
    fig3 = [
        ("a", "mu", (0.1, 0.5, 1.0), "hysteresis and jump disappear as mu increases"),
        ("b", "k2", (0.1, 0.5, 1.0), "hysteresis and jump disappear as k2 increases"),
        ("c", "k1", (0.1, 0.5, 1.0), "the effect of k1 is not significant"),
        ("d", "beta", (0.1, 0.5, 1.0),
         "as beta increases hysteresis and jump become more severe but the amplitude decreases"),
        ("e", "lambda", (0.5, 1.0, 2.0), "as lambda decreases the jump and hysteresis disappear"),
        ("f", "alpha", (0.0, 0.3, 0.6), "the topology of the jump and hysteresis is strongly modified by alpha"),
    ]
    for panel, name, values, says in fig3:
        out.append(Panel(
            f"fig03{panel}", 3, f"({panel}) effect of {name} on the amplitude-response curves", "amplitude",
            {**{k: v for k, v in FIG1.items() if k != name}, "gamma": -1.0, **REST}, {"F": f_axis, name: _vals(*values)}, {},
            f"Caption: Omega=1 and the parameters of Fig. 1. Text: {says}. (The caption and the text disagree on "
            "the panel letters; we follow the caption's order mu, k2, k1, beta, lambda, alpha.)",
            amp_chosen + f" gamma = -1 (Fig. 1 leaves gamma as its varied parameter; we take the hysteretic "
            f"value); {name} in {set(values)} (values unstated).",
            quick_axes={"F": f_quick, name: _vals(values[0], values[-1])}, quick_options=_AMP_QUICK))
    # Fig. 4: frequency response
    fr_chosen = "eps = 1 (unstated). Omega from 0.1 to 3 (range unstated). " + sweep_text
    out.append(Panel(
        "fig04", 4, "Frequency-response curve", "amplitude", {**FIG4, **REST}, {"Omega": om_axis}, {},
        "Caption: alpha=0, beta=k1=k2=0.5, mu=0.25, lambda=1, gamma=1, F=0.65. Text: analytical resonance "
        "curve A(Omega).",
        fr_chosen, quick_axes={"Omega": om_quick}, quick_options=_AMP_QUICK))
    fig56 = [
        (5, "a", "mu", (0.1, 0.25, 0.5), "as mu increases the resonance peak decreases and the resonance disappears"),
        (5, "b", "k2", (0.1, 0.5, 1.0), "as k2 increases the peak amplitude increases and the resonance frequency decreases"),
        (5, "c", "k1", (0.1, 0.5, 1.0), "as k1 increases the resonance peak decreases and the resonance disappears"),
        (5, "d", "beta", (0.1, 0.5, 1.0), "as beta increases the resonance peak decreases and the resonance disappears"),
        (6, "a", "lambda", (0.5, 1.0, 2.0), "lambda acts like mu and k1 (the peak decreases)"),
        (6, "b", "alpha", (0.0, 0.3, 0.6), "as alpha increases the resonance frequency decreases"),
        (6, "c", "F", (0.3, 0.65, 1.0), "as F increases the curve widens; the resonance frequency is unchanged"),
    ]
    for fig, panel, name, values, says in fig56:
        out.append(Panel(
            f"fig0{fig}{panel}", fig, f"({panel}) effect of {name} on the frequency-response curves", "amplitude",
            {**{k: v for k, v in FIG4.items() if k != name}, **REST}, {"Omega": om_axis, name: _vals(*values)}, {},
            f"Caption: the parameters of Fig. 6 (we read: of Fig. 4). Text: {says}.",
            fr_chosen + f" {name} in {set(values)} (values unstated).",
            quick_axes={"Omega": om_quick, name: _vals(values[0], values[-1])}, quick_options=_AMP_QUICK))
    # Figs. 7-9: bifurcation + LLE
    bif_chosen = ("eps = 1 (unstated); (x0, v0) = (1, 1) (Section 4). F from 0 to 30 in steps of 0.05, 601 values (range unstated). "
                  "Each F integrated 300 forcing periods of transient, then 300 recorded; the last 100 stroboscopic "
                  "samples plotted; RK4 with step control (max step 0.02).")
    sets = [(7, FIG7, "Omega = 1 (primary resonance)"), (8, FIG8, "Omega = 1/3 (superharmonic)"),
            (9, FIG9, "Omega = 3, beta = k1 = k2 = 0.5 (subharmonic)")]
    for fig, params, what in sets:
        out.append(Panel(
            f"fig0{fig}", fig, f"Bifurcation diagram and largest Lyapunov exponent versus F, {what}", "bifurcation",
            {**params, **X0V0}, {"F": _rng(0.0, 30.0, 601)}, dict(_SIM_FULL),
            "Caption: bifurcation diagram (upper frame) and Lyapunov exponent (lower frame) versus F at "
            + ", ".join(f"{k}={_fmt(v)}" for k, v in params.items() if k != "eps")
            + ". Text: transitions between quasiperiodic, periodic, non-periodic and chaotic motion; chaos "
            "most abundant in the superharmonic state; some intermittent domains where the exponent and the "
            "diagram disagree.",
            bif_chosen, quick_axes={"F": _rng(0.0, 30.0, 16)}, quick_options={**_SIM_QUICK, "samples": 20}))
    # Figs. 10-12: phase portraits
    for fig, params, values in ((10, FIG7, (2, 5, 10, 15)), (11, FIG8, (2, 5, 10, 15)), (12, FIG9, (5, 10, 15))):
        out.append(Panel(
            f"fig{fig}", fig, f"Phase portraits for several F with the parameters of Fig. {fig - 3}", "trajectory",
            {**params, **X0V0}, {"F": _vals(*values)}, {"transient_periods": 300, "periods": 30, "points_per_period": 200},
            f"Caption: various phase portraits for several values of F with the parameters of Fig. {fig - 3} "
            f"({len(values)} panels). Text: phase portraits show quasiperiodic, non-periodic or chaotic motion "
            "where the diagram forecasts period-1.",
            f"F in {set(values)} (the paper does not give its F values); 300 transient periods, 30 plotted, "
            "200 points per period; (x0, v0) = (1, 1).",
            quick_options={"transient_periods": 20, "periods": 5, "points_per_period": 40}))
    # Figs. 13-15: basins
    basin_chosen = ("Grid x0, v0 in [-3, 3] x [-3, 3], 81 x 81 (window and resolution unstated); each point runs "
                    "until its outcome has settled (adaptive durations, at most 5000 transient and 300 averaging "
                    "periods); regular = periodic or quasiperiodic, chaotic = largest exponent above 0.01 and 3 "
                    "standard errors above 0, escaped = |x| or |v| above 1e5. Every point is labelled by the "
                    "attractor it reaches (ids from the job's merged catalogue) and runs a twin from (x0 + 1e-6, "
                    "v0 + 1e-6): a point whose twin reaches another outcome is flagged sensitive.")
    grid = {"x0": _rng(-3.0, 3.0, 81), "v0": _rng(-3.0, 3.0, 81)}
    qgrid = {"x0": _rng(-3.0, 3.0, 7), "v0": _rng(-3.0, 3.0, 7)}
    for panel, F in (("a", 5.0), ("b", 10.0), ("c", 15.0)):
        out.append(Panel(
            f"fig13{panel}", 13, f"({panel}) Basin of chaoticity, primary resonance, F = {_fmt(F)}", "basin",
            {**FIG7, "F": F}, grid, dict(_SIM_FULL),
            f"Caption: basins of chaoticity in the primary resonant state, (a) F=5, (b) F=10, (c) F=15 (parameters "
            "not stated; we use Fig. 7's). Text: chaos is more abundant in the superharmonic state than in the "
            "primary and subharmonic ones.",
            basin_chosen + " Parameters: Fig. 7's (Omega = 1).",
            quick_axes=qgrid, quick_options=dict(_SIM_QUICK)))
    for fig, params, name in ((14, FIG8, "superharmonic, Omega = 1/3 (Fig. 8 set)"),
                              (15, FIG9, "subharmonic, Omega = 3 (Fig. 9 set)")):
        out.append(Panel(
            f"fig{fig}", fig, f"Basin of chaoticity, {name}, F = 10", "basin",
            {**params, "F": 10.0}, grid, dict(_SIM_FULL),
            f"Caption: basin of chaoticity in the {name.split(',')[0]} resonant state (no parameters given). Text: "
            "chaos is more abundant in the superharmonic state than in the primary and subharmonic ones.",
            basin_chosen + f" Parameters: the Fig. {fig - 6} set, F = 10 (F unstated; the middle value of Fig. 13).",
            quick_axes=qgrid, quick_options=dict(_SIM_QUICK)))
    # Fig. 15's set as F grows: the erosion profile of its attractors' basins (issue 25)
    erosion_box = {"x0_min": -3.0, "x0_max": 3.0, "v0_min": -3.0, "v0_max": 3.0}
    out.append(Panel(
        "fig15e", 15, "Erosion of the basins as F grows, subharmonic set (Fig. 15's parameters)", "attractors",
        dict(FIG9), {"F": _rng(2.0, 14.0, 13)},
        {**_SIM_FULL, **erosion_box, "ic_x0_num": 41, "ic_v0_num": 41},
        "Not in the paper: its Fig. 15 is one basin, at one F. How that basin erodes as F grows is what a "
        "researcher asks next. Text: chaos is more abundant in the superharmonic state than in the primary and "
        "subharmonic ones.",
        "The attractors each initial condition of a 41 x 41 grid over [-3, 3] x [-3, 3] reaches, at F = 2, 3, ..., "
        "14, each followed along F by its strobe set; for each the integrity factor IF (the radius of the largest "
        "disc inside its basin) and the local integrity measure LIM (the largest disc centred on the attractor), "
        "with the grid step as their uncertainty; the basin fraction is the global integrity measure.",
        quick_axes={"F": _rng(6.0, 12.0, 3)},
        quick_options={**_SIM_QUICK, "ic_x0_num": 7, "ic_v0_num": 7}))
    return out


#: The true orbits drawn over every amplitude panel: continuation options (full, quick).
TRUE_ORBITS = {"max_points": 2000}
TRUE_ORBITS_QUICK = {"max_points": 30, "check": "none", "ds_max": 0.2}


def _with_overlays(items: list[Panel]) -> list[Panel]:
    for p in items:
        if p.kind == "amplitude":
            p.overlay = "continuation"
            p.chosen += (" True orbits: a continuation job seeded from every harmonic-balance solution at the "
                         "axis's first value (for each family value), the period-1 orbits followed over the "
                         "axis's range, drawn thick and translucent (stable solid, unstable dashed, bifurcations "
                         "marked).")
    return items


PANELS = _with_overlays(panels())


# ----------------------------------------------------------------------------- running


@dataclass
class Outcome:
    panel: Panel
    job_id: str | None = None
    status: str = "not submitted"
    png: str | None = None
    finding: str = ""
    disagree: list = field(default_factory=list)
    seconds: float = 0.0
    error: str = ""
    overlay_id: str | None = None


def _request_of(panel: Panel, quick: bool) -> tuple[dict, dict, dict]:
    axes = panel.quick_axes if (quick and panel.quick_axes) else panel.axes
    options = {**panel.options, **(panel.quick_options if quick else panel.full_options)}
    return dict(panel.params), dict(axes), options


def true_orbits_request(ds, quick: bool = False) -> dict:
    """The continuation request of an amplitude panel's true orbits, from its dataset ``ds``: the
    period-1 orbits through every harmonic-balance solution at the first value of the swept axis,
    for every family value (one seed each), followed over the axis's range."""
    import numpy as np

    dims = [d for d in ds["A"].dims if d != "branch"]
    main, family = dims[0], (dims[1] if len(dims) > 1 else None)
    x = np.asarray(ds[main].values, dtype=float)
    from rayduff_kernels.model import PARAMETERS  # (the model's names; loaded with the kinds' code, as here)

    names = {p.name for p in PARAMETERS}
    fixed = {k: float(v) for k, v in ds.attrs.items() if k in names and k not in dims}
    seeds = []
    for j in range(ds.sizes[family] if family else 1):
        A = np.asarray((ds.isel({family: j}) if family else ds)["A"].transpose(main, "branch").values, dtype=float)
        own = {family: float(ds[family].values[j])} if family else {}
        for k in np.flatnonzero(np.isfinite(A[0])):
            seeds.append({"from": "harmonic_balance", "solution": int(k), "value": float(x[0]), "params": own})
    return {"params": fixed, "parameter": main, "range": [float(x.min()), float(x.max())], "seeds": seeds,
            "options": dict(TRUE_ORBITS_QUICK if quick else TRUE_ORBITS)}


def run(client: Client, out: str | os.PathLike, *, quick: bool = False, only: list[str] | None = None,
        max_in_flight: int = 4, log=print, progress: bool = False) -> list[Outcome]:
    """Submit every panel (at most ``max_in_flight`` at a time) and, once an amplitude panel's
    job is done, its true orbits; collect PNGs and findings, write ``index.md`` and ``jobs.json``
    into ``out`` (with ``only``: the other panels' entries kept from an earlier run there)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    todo = [p for p in PANELS if not only or p.key in only or str(p.figure) in only or f"fig{p.figure:02d}" in only]
    kept = _earlier(out, {p.key for p in todo}) if only else {}
    outcomes = {p.key: Outcome(p) for p in todo}
    pending = list(todo)
    running: dict[str, tuple[Panel, Any, float, Any]] = {}  # key -> (panel, job, started, overlay job or None)
    t0 = time.monotonic()
    while pending or running:
        while pending and len(running) < max_in_flight:
            panel = pending[0]
            params, axes, options = _request_of(panel, quick)
            try:
                job = client.submit(panel.kind, params=params, axes=axes, options=options)
            except ProblemError as exc:
                if exc.status in (429, 503) and running:
                    break  # the server's queue is full: wait for a job to finish
                pending.pop(0)
                outcomes[panel.key].status = "rejected"
                outcomes[panel.key].error = str(exc)
                log(f"{panel.key}: rejected: {exc}")
                continue
            pending.pop(0)
            running[panel.key] = (panel, job, time.monotonic(), None)
            outcomes[panel.key].job_id = job.id
            log(f"{panel.key}: submitted {panel.kind} job {job.id}")
        time.sleep(0.3)
        for key in list(running):
            panel, job, started, over = running[key]
            watched = over or job
            info = watched.status()
            if info.get("status") not in TERMINAL:
                continue
            o = outcomes[key]
            if over is None and panel.overlay and info["status"] == "successful":
                try:  # the panel's own job is done: now its true orbits
                    request = true_orbits_request(job.dataset().load(), quick)
                    over = client.submit(panel.overlay, params=request.pop("params"), options=request.pop("options"),
                                         inputs=request)
                except Exception as exc:  # keep the panel without its overlay, saying why
                    o.error = f"true orbits not submitted: {type(exc).__name__}: {exc}"
                    log(f"{key}: {o.error}")
                else:
                    running[key] = (panel, job, started, over)
                    o.overlay_id = over.id
                    log(f"{key}: submitted {panel.overlay} job {over.id} (true orbits)")
                    continue
            del running[key]
            o.status = info["status"] if over is None else job.status().get("status", info["status"])
            o.seconds = time.monotonic() - started
            if info["status"] != "successful":
                o.error = (o.error + "; " if o.error else "") + (info.get("message") or info["status"])
                log(f"{key}: {info['status']}: {o.error}")
                if o.status != "successful":
                    continue
                over = None
            try:
                _collect(o, job, out, over)
            except Exception as exc:  # keep going: one broken panel must not lose the others
                o.error = f"{type(exc).__name__}: {exc}"
                log(f"{key}: could not collect results: {o.error}")
            log(f"{key}: done in {o.seconds:.1f} s")
    total = time.monotonic() - t0
    results = [outcomes[p.key] for p in todo]
    _write_index(out, results, quick=quick, total=total, server=client.url, kept=kept, only=only)
    return results


def _collect(o: Outcome, job, out: Path, over=None) -> None:
    png = out / f"{o.panel.key}.png"
    # the kinds' own code (imported here, not with the package: it loads the kernels)
    from worker.registry import get_kind
    from worker.figures import render

    ds = job.dataset().load()
    overlay = over.dataset().load() if over is not None else None
    try:
        job.plot(png, overlay=over)
    except ProblemError:  # the server could not draw it: draw it here from the data
        png.write_bytes(render(ds, overlay=overlay))
    o.png = png.name
    kind = get_kind(o.panel.kind)
    o.finding, o.disagree = kind.findings(ds, overlay) if overlay is not None else kind.findings(ds)


def _earlier(out: Path, rerun: set[str]) -> dict[str, tuple[dict, str]]:
    """The entries of an earlier run in ``out`` of the panels not in ``rerun``: key -> (its
    ``jobs.json`` record, its section of ``index.md``)."""
    try:
        records = {r["key"]: r for r in json.loads((out / "jobs.json").read_text(encoding="utf-8"))}
        index = (out / "index.md").read_text(encoding="utf-8")
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    sections = {}
    for m in re.finditer(r"^#### (\S+): .*?(?=^#{2,4} |\Z)", index, flags=re.M | re.S):
        sections[m.group(1)] = m.group(0).rstrip("\n") + "\n"
    return {k: (r, sections[k]) for k, r in records.items() if k not in rerun and k in sections}


def _axes_text(axes: dict) -> str:
    parts = []
    for name, spec in axes.items():
        if "values" in spec:
            parts.append(f"{name} ∈ {{{', '.join(_fmt(v) for v in spec['values'])}}}")
        else:
            parts.append(f"{name} = {_fmt(spec['start'])} … {_fmt(spec['stop'])} ({spec['num']} values)")
    return "; ".join(parts)


def _write_index(out: Path, results: list[Outcome], *, quick: bool, total: float, server: str,
                 kept: dict | None = None, only: list[str] | None = None) -> None:
    kept = kept or {}
    if kept:
        run_text = (f"Panels {', '.join(o.panel.key for o in results)} regenerated by `rayduff paper --only "
                    f"{' '.join(only or [])}{' --quick' if quick else ''}` against {server.rstrip('/')} in "
                    f"{total / 60:.1f} min; the others are kept from the earlier run "
                    f"({len(kept)} panels, their jobs as listed).")
    else:
        run_text = (f"Generated by `rayduff paper{' --quick' if quick else ''}` against {server.rstrip('/')} in "
                    f"{total / 60:.1f} min ({'QUICK resolution: tiny grids and short windows; the findings below describe the quick run only' if quick else 'full resolution'}).")
    lines = [
        "# The paper's figures, recomputed with rayduff",
        "",
        "Miwadinou, Monwanou, Aïnamon, Chabi Orou, *Regular and chaotic behaviors of modified Rayleigh–Duffing "
        "oscillator* (`shared/paper/rayleigh-duffing.tex`). Every panel below is one rayduff job; the picture is "
        "the service's `/jobs/{id}/plot.png`, the findings are computed from the job's dataset.",
        "",
        run_text,
        "",
        "Conventions everywhere: eps = 1 (the paper never states it); amplitude figures show every "
        "first-order harmonic-balance solution of the paper's Eq. 2-3 (stable solid, unstable dashed), the "
        "brute-force simulated sweep up (▲) and down (▼) and the real positive roots of the paper's printed "
        "polynomial Eq. 8-9 (×); escaped values are marked in red along the axis. Over them, thick and "
        "translucent, the true period-1 orbits (a continuation job seeded from the harmonic-balance solutions: "
        "stable solid, unstable dashed; folds ■, period doublings ◆, Neimark-Sacker points ●).",
        "",
    ]
    order = {p.key: i for i, p in enumerate(PANELS)}
    entries = sorted([("new", o.panel.key, o) for o in results] + [("kept", k, v) for k, v in kept.items()],
                     key=lambda e: order.get(e[1], len(order)))
    lines += ["## Where we disagree with the paper", ""]
    flagged = [(key, e) for what, key, e in entries if (e.disagree if what == "new" else e[0].get("disagree"))]
    if flagged:
        lines += ["Computed from the results below, not written by hand; one line per panel.", ""]
        for what, key, e in entries:
            disagree = e.disagree if what == "new" else e[0].get("disagree")
            figure = e.panel.figure if what == "new" else e[0].get("figure")
            if disagree:
                lines.append(f"- **Fig. {figure}** ({key}): " + "; ".join(disagree) + ".")
    else:
        lines.append("- Nothing flagged automatically.")
    failed = [o for o in results if o.status != "successful" or o.error]
    if failed:
        lines += ["", "## Panels that did not complete", ""]
        for o in failed:
            lines.append(f"- {o.panel.key}: {o.status} {o.error}")
    lines += ["", "## Figures", ""]
    current = None
    for what, key, e in entries:
        figure = e.panel.figure if what == "new" else e[0].get("figure")
        if figure != current:
            current = figure
            lines += [f"### Figure {figure}", ""]
        if what == "kept":
            lines += [e[1]]
            continue
        o, p = e, e.panel
        params, axes, options = _request_of(p, quick)
        jobs = f"`{o.job_id}` ({p.kind}, {o.status}, {o.seconds:.0f} s)"
        if o.overlay_id:
            jobs += f"; true orbits: `{o.overlay_id}` ({p.overlay})"
        lines += [
            f"#### {p.key}: {p.title}",
            "",
            f"![{p.key}]({o.png})" if o.png else "*(no picture)*",
            "",
            "| | |",
            "|---|---|",
            f"| job | {jobs} |",
            f"| parameters | {', '.join(f'{k} = {_fmt(v)}' for k, v in params.items())} |",
            f"| axes | {_axes_text(axes)} |",
            f"| options | {', '.join(f'{k} = {v}' for k, v in options.items()) or 'defaults'} |",
            f"| the paper says | {p.paper} |",
            f"| we chose | {('(for the full run; this quick run uses the axes and options above) ' if quick else '') + p.chosen} |",
            f"| we find | {o.finding or o.error or '—'} |",
            "",
        ]
    (out / "index.md").write_text("\n".join(lines), encoding="utf-8")
    records = [{"key": o.panel.key, "figure": o.panel.figure, "job": o.job_id, "status": o.status, "kind": o.panel.kind,
                "seconds": round(o.seconds, 1), "png": o.png, "disagree": o.disagree, "overlay_job": o.overlay_id,
                "request": dict(zip(("params", "axes", "options"), _request_of(o.panel, quick)))} for o in results]
    records += [rec for rec, _ in kept.values()]
    records.sort(key=lambda r: order.get(r["key"], len(order)))
    (out / "jobs.json").write_text(json.dumps(records, indent=2), encoding="utf-8")
