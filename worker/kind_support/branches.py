"""Reading a continuation or bifurcation-curve dataset back: each branch's points, stable stretches and bifurcations, each curve's points and end points, and whether such a job fits over another job's plot.

What the plots (:func:`worker.kind_support.plotting.draw_branches`, ``draw_curves``), the findings
and the overlays share; numpy and xarray only. Missing values (a branch's padding, a running
job's unwritten chunk) read as NaN and are dropped here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rayduff_kernels.continuation import BIFURCATION_KINDS
from rayduff_kernels.validation import InputError

from .orbits import CONTINUABLE, SEED_SOURCES, STOP_REASONS
from .reading import model_params

__all__ = ["BranchView", "CurveView", "branches", "curves", "stable_intervals", "existence", "describe_branch",
           "branch_label", "overlay_mismatch", "check_overlay", "fitting", "loses_stability", "request_seeds", "interval_text", "describe_bifurcation", "SHORT", "LONG", "continued_of", "family_of", "CURVE_END_KINDS"]

#: Short labels of the bifurcation kinds (plots), and the words for them (findings).
SHORT = {"fold": "LP", "branch_point": "BP", "period_doubling": "PD", "neimark_sacker": "NS",
         "resonance_1_1": "R1", "resonance_1_2": "R2"}
LONG = {"fold": "fold", "branch_point": "branch point", "period_doubling": "period doubling",
        "neimark_sacker": "Neimark-Sacker point", "resonance_1_1": "1:1 resonance", "resonance_1_2": "1:2 resonance"}
#: The codimension-two points that end a curve (a bifurcation-curve dataset's ``end_kind`` flag).
CURVE_END_KINDS = ("resonance_1_1", "resonance_1_2")


def _code(value, meanings, missing="not computed") -> str:
    v = float(value)
    return meanings[int(v)] if math.isfinite(v) and 0 <= v < len(meanings) else missing


def _f(values) -> np.ndarray:
    return np.asarray(values, dtype=float)


@dataclass
class BranchView:
    """One branch of a continuation dataset, its missing tail dropped: arrays of its n points."""

    index: int
    parameter: str
    params: dict[str, float]           # every other model parameter of the branch
    seed: str                          # where it started, in words
    period: int
    stop_reason: str
    values: np.ndarray                 # (n,) the parameter
    amplitude: np.ndarray
    offset: np.ndarray
    x_strobe: np.ndarray               # (n, period)
    multipliers: np.ndarray            # (n, 2) complex
    stable: np.ndarray                 # (n,) bool
    unresolved: int                    # points whose half-step check disagrees
    bifurcations: list[dict] = field(default_factory=list)   # kind, value, amplitude, x, multipliers, index, ...


def family_of(ds) -> tuple[str, ...]:
    """The model parameters that are coordinates on the branch (curve) dimension: those that
    differ between the job's seeds."""
    dim = "branch" if "branch" in ds.dims else "curve"
    return tuple(n for n in CONTINUABLE if n in ds.coords and ds.coords[n].dims == (dim,))


def continued_of(ds) -> tuple[str, ...]:
    """The parameters a continuation (one) or bifurcation-curve (two) dataset varies along its branches."""
    second = ds.attrs.get("second_parameter")
    return (ds.attrs["parameter"],) + ((second,) if second else ())


def _seed_text(ds, b: int) -> str:
    seeds = request_seeds(ds)
    src = _code(ds["seed_source"].values[b], SEED_SOURCES)
    seed = seeds[b] if b < len(seeds) else {}
    name = ds.attrs["parameter"]
    if src == "harmonic_balance":
        return f"harmonic-balance solution {seed.get('solution', '?')} at {name} = {seed.get('value', float('nan')):.6g}"
    if src == "state":
        return (f"the state (x, v) = ({seed.get('x', float('nan')):.4g}, {seed.get('v', float('nan')):.4g}) at "
                f"{name} = {seed.get('value', float('nan')):.6g}")
    return f"point {seed.get('point', '?')} of job {str(seed.get('job', '?'))[:12]}"


def request_seeds(ds) -> list[dict]:
    """The seeds of the job's request (its ``request`` attribute), as checked."""
    import json

    try:
        return list(json.loads(ds.attrs.get("request", "{}"))["inputs"]["seeds"])
    except (KeyError, TypeError, ValueError):
        return []


def branches(ds) -> list[BranchView]:
    """Every branch of a continuation dataset ``ds`` (in branch order), with its bifurcations."""
    name = ds.attrs["parameter"]
    out = []
    for b in range(ds.sizes["branch"]):
        sub = ds.isel(branch=b)
        n = int(np.nan_to_num(float(sub["points"].values), nan=0.0))
        period = int(np.nan_to_num(float(sub["period"].values), nan=1.0)) or 1
        pts = slice(0, n)
        mult = _f(sub["multiplier_real"].values[pts]) + 1j * _f(sub["multiplier_imag"].values[pts])
        view = BranchView(
            index=b, parameter=name, params={k: v for k, v in model_params(ds, {"branch": b}).items() if k != name},
            seed=_seed_text(ds, b), period=period, stop_reason=_code(sub["stop_reason"].values, STOP_REASONS),
            values=_f(sub[name].values[pts]), amplitude=_f(sub["amplitude"].values[pts]),
            offset=_f(sub["offset"].values[pts]), x_strobe=_f(sub["x_strobe"].values[pts, :period]).reshape(n, period),
            multipliers=mult.reshape(n, 2), stable=_f(sub["stable"].values[pts]) == 1,
            unresolved=int(np.sum(_f(sub["resolved"].values[pts]) == 0)))
        found = int(np.nan_to_num(float(sub["bifurcations_found"].values), nan=0.0))
        for k in range(min(found, sub.sizes["bifurcation"])):
            at = sub.isel(bifurcation=k)
            view.bifurcations.append({
                "kind": _code(at["bifurcation_kind"].values, BIFURCATION_KINDS),
                "value": float(at["bifurcation_value"].values), "amplitude": float(at["bifurcation_amplitude"].values),
                "x": float(at["bifurcation_x"].values), "index": int(at["bifurcation_index"].values),
                "multipliers": _f(at["bifurcation_multiplier_real"].values) + 1j * _f(at["bifurcation_multiplier_imag"].values),
                "tolerance": float(at["bifurcation_tolerance"].values),
                "bracket": (float(at["bifurcation_bracket_low"].values), float(at["bifurcation_bracket_high"].values)),
                "resolved": float(at["bifurcation_resolved"].values),
            })
        if found > len(view.bifurcations):
            view.bifurcations.append({"kind": "more", "count": found - len(view.bifurcations)})
        out.append(view)
    return out


def existence(b: BranchView) -> tuple[float, float]:
    """The parameter range the branch covers (its folds are its turning points, located exactly)."""
    vals = [v for v in b.values] + [p["value"] for p in b.bifurcations if p["kind"] == "fold"]
    return (float(np.min(vals)), float(np.max(vals))) if vals else (math.nan, math.nan)


def stable_intervals(b: BranchView) -> list[tuple[float, float]]:
    """The parameter values at which the branch has a stable orbit, as sorted disjoint intervals:
    its runs of stable points, each ending at the located bifurcation where stability changes
    (a run that passes a fold covers both sides of it once merged)."""
    runs = []
    edge = {p["index"]: p["value"] for p in b.bifurcations if "index" in p}
    i, n = 0, b.values.size
    while i < n:
        if not b.stable[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and b.stable[j + 1]:
            j += 1
        lo = edge.get(i - 1, b.values[i]) if i > 0 else b.values[i]
        hi = edge.get(j, b.values[j]) if j < n - 1 else b.values[j]
        seen = b.values[i:j + 1]
        runs.append((float(min(lo, hi, seen.min())), float(max(lo, hi, seen.max()))))
        i = j + 1
    merged: list[tuple[float, float]] = []
    for lo, hi in sorted(runs):
        if merged and lo <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
        else:
            merged.append((lo, hi))
    return merged


def loses_stability(b: BranchView) -> dict | None:
    """The first bifurcation along the branch at which its orbit goes from stable to unstable."""
    n = b.values.size
    for p in b.bifurcations:
        i = p.get("index", -1)
        if 0 <= i < n - 1 and b.stable[i] and not b.stable[i + 1]:
            return p
    return None


def interval_text(intervals) -> str:
    """``[a, b], [c, d]`` (``nowhere`` for none)."""
    if not intervals:
        return "nowhere"
    return ", ".join(f"[{a:.6g}, {b:.6g}]" if a != b else f"{a:.6g}" for a, b in intervals)


def branch_label(b: BranchView, family: tuple[str, ...] = ()) -> str:
    """``branch 2 (period 2), gamma = -1``: the legend entry of a branch (``family``: the
    parameters that differ between the job's branches)."""
    fam = ", ".join(f"{k} = {b.params[k]:g}" for k in family if k in b.params)
    return f"branch {b.index}" + (f" (period {b.period})" if b.period > 1 else "") + (f", {fam}" if fam else "")


def describe_bifurcation(p: dict, name: str) -> str:
    """``period doubling at F = 0.454083 (multipliers -1, 0.1)``."""
    if p["kind"] == "more":
        return f"{p['count']} more not stored"
    mu = p["multipliers"]
    mult = ", ".join(f"{m.real:.4g}{m.imag:+.4g}i" if abs(m.imag) > 0 else f"{m.real:.4g}" for m in mu)
    return f"{LONG[p['kind']]} at {name} = {p['value']:.6f} (multipliers {mult})"


def describe_branch(b: BranchView, family: tuple[str, ...] = ()) -> str:
    """One branch in words: seed, range of existence, stable stretches, bifurcations, end."""
    name = b.parameter
    fam = ", ".join(f"{k} = {b.params[k]:g}" for k in family if k in b.params)
    head = f"Branch {b.index}" + (f" ({fam})" if fam else "") + f", from {b.seed}"
    if b.values.size == 0:
        return head + ": **no periodic orbit could be corrected from the seed**."
    lo, hi = existence(b)
    bits = [f"period {b.period}, {b.values.size} points, exists for {name} in [{lo:.6g}, {hi:.6g}]",
            f"stable for {name} in {interval_text(stable_intervals(b))}"]
    if b.bifurcations:
        bits.append("; ".join(describe_bifurcation(p, name) for p in b.bifurcations))
    else:
        bits.append("no bifurcation")
    bits.append(f"ended: {b.stop_reason.replace('_', ' ')}")
    if b.unresolved:
        bits.append(f"**{b.unresolved} points move by more than resolution_tol at half the step**")
    return head + ": " + "; ".join(bits) + "."


# ---------------------------------------------------------------------- curves (codim 2)
@dataclass
class CurveView:
    """One curve of a bifurcation-curve dataset: its n points (missing ones dropped)."""

    index: int
    kind: str                          # the bifurcation followed
    parameters: tuple[str, str]
    params: dict[str, float]
    seed: str
    values: np.ndarray                 # (n, 2): the two parameters
    valid: np.ndarray                  # (n,) bool
    start: tuple[float, float]         # where the bifurcation was found on the seed's branch
    ends: list[dict] = field(default_factory=list)   # per end (decreasing, increasing): stop, special point


def curves(ds) -> list[CurveView]:
    """Every curve of a bifurcation-curve dataset ``ds``."""
    first, second = continued_of(ds)
    out = []
    for c in range(ds.sizes["curve"]):
        sub = ds.isel(curve=c)
        n = int(np.nan_to_num(float(sub["points"].values), nan=0.0))
        vals = np.stack([_f(sub[first].values[:n]), _f(sub[second].values[:n])], axis=1) if n else np.zeros((0, 2))
        view = CurveView(index=c, kind=ds.attrs.get("bifurcation_kind", "?"), parameters=(first, second),
                         params={k: v for k, v in model_params(ds, {"curve": c}).items() if k not in (first, second)},
                         seed=_seed_text(ds, c),
                         values=vals, valid=_f(sub["valid"].values[:n]) == 1,
                         start=(float(sub[f"start_{first}"].values), float(sub[f"start_{second}"].values)))
        for e in range(sub.sizes["end"]):
            at = sub.isel(end=e)
            view.ends.append({"stop": _code(at["end_stop_reason"].values, STOP_REASONS),
                              "kind": _code(at["end_kind"].values, CURVE_END_KINDS, ""),
                              "values": (float(at[f"end_{first}"].values), float(at[f"end_{second}"].values))})
        out.append(view)
    return out


# ---------------------------------------------------------------------- overlays
def _misfit(ds, params: dict[str, float], continued: tuple[str, ...]) -> str | None:
    """Why a branch with model parameters ``params`` does not belong on a plot of ``ds``: a
    parameter (not continued) that is neither ``ds``'s fixed value nor one of its axis values."""
    for name in CONTINUABLE:
        if name in continued or name not in params:
            continue
        value = params[name]
        if name in ds.coords:  # a scanned axis (or one value of it, in a plot's panel)
            allowed = np.asarray(ds.coords[name].values, dtype=float).ravel()
            if not np.any(np.isclose(allowed, value, rtol=1e-12, atol=1e-15)):
                return f"{name} = {value:g}, not a value of this plot's {name} ({', '.join(f'{v:g}' for v in allowed)})"
        elif name in ds.attrs and not math.isclose(float(ds.attrs[name]), value, rel_tol=1e-12, abs_tol=1e-15):
            return f"{name} = {value:g}; this plot's {name} is {float(ds.attrs[name]):g}"
    return None


def fitting(ds, views: list) -> list:
    """The branches (curves) of ``views`` whose parameters are ``ds``'s (those drawn over its plot)."""
    return [v for v in views if _misfit(ds, v.params, ()) is None]  # (their params leave the continued ones out)


def overlay_mismatch(ds, overlay, axes: tuple[str, ...]) -> str | None:
    """Why ``overlay`` (a continuation or bifurcation-curve dataset) cannot be drawn over a plot
    of ``ds`` whose axes show ``axes``, or None: it must continue exactly those parameters,
    and at least one of its branches must have ``ds``'s other model parameters (each a fixed
    value of ``ds`` or one of its axis values, a family member); only those are drawn."""
    continued = continued_of(overlay)
    if not axes:
        return f"this plot of {ds.attrs.get('kind')} has no parameter axis to draw branches along"
    if set(continued) != set(axes):
        return (f"job {overlay.attrs.get('job_id')} continues {', '.join(continued)}; this plot shows "
                f"{', '.join(axes)}")
    dim = "branch" if "branch" in overlay.dims else "curve"
    reasons = [_misfit(ds, model_params(overlay, {dim: b}), continued) for b in range(overlay.sizes[dim])]
    if all(reasons):
        return f"none of its {dim} dimension's members fits this plot (its {dim} 0 has {reasons[0]})"
    return None


def check_overlay(kind, ds, overlay) -> None:
    """Refuse ``overlay`` (a dataset) over a plot of ``ds`` by ``kind`` with an
    :class:`InputError` at ``overlay``: a kind not in ``kind.overlay_kinds``, other continued
    parameters than ``kind.overlay_axes(ds)``, or other fixed parameters (:func:`overlay_mismatch`)."""
    other = overlay.attrs.get("kind")
    if other not in kind.overlay_kinds:
        takes = f"takes overlays of kind {', '.join(kind.overlay_kinds)}" if kind.overlay_kinds else "takes no overlay"
        raise InputError(("overlay",), f"a {kind.name} plot {takes}; job {overlay.attrs.get('job_id')} is {other!r}",
                         code="not_allowed")
    problem = overlay_mismatch(ds, overlay, kind.overlay_axes(ds))
    if problem:
        raise InputError(("overlay",), problem, code="conflict")
