"""Reading a job's dataset back: forcing periods, runs of a mask along an axis, escape times, one point's parameters,
how a refined map's points are known, a basin's attractor catalogue.

What the kinds' plots (:mod:`worker.kind_support.plotting`) and findings (``Kind.findings``) share;
numpy and xarray only.
"""

from __future__ import annotations

import json

import numpy as np

from rayduff_kernels.model import PARAMETERS, forcing_period
from rayduff_kernels.types import Regime

from ..refinement import COMPUTED

__all__ = ["forcing_periods", "runs", "escape_times", "point_of", "model_params", "COMPUTED", "known_counts",
           "known_note", "attractors", "attractor_name", "kind_words", "share_text"]


def forcing_periods(ds, times) -> np.ndarray:
    """``times`` (dimensionless time, a DataArray of ``ds``) in forcing periods T = 2*pi/Omega,
    Omega from the dataset: its coordinate where Omega is scanned, else the fixed value in its
    attributes (every job's dataset carries one or the other)."""
    omega = ds["Omega"].broadcast_like(times).transpose(*times.dims) if "Omega" in ds.coords else ds.attrs["Omega"]
    return np.asarray(times, dtype=float) / forcing_period(np.asarray(omega, dtype=float))


def runs(x: np.ndarray, mask: np.ndarray, max_runs: int = 4) -> str:
    """Contiguous runs of ``mask`` along ``x`` as "[a, b], [c, d]" (single points as "a")."""
    mask = np.asarray(mask, dtype=bool)
    runs = []
    i, n = 0, len(mask)
    while i < n:
        if mask[i]:
            j = i
            while j + 1 < n and mask[j + 1]:
                j += 1
            runs.append((x[i], x[j]))
            i = j + 1
        else:
            i += 1
    if not runs:
        return "nowhere"
    parts = [f"{a:.3g}" if a == b else f"[{a:.3g}, {b:.3g}]" for a, b in runs[:max_runs]]
    more = len(runs) - max_runs
    return ", ".join(parts) + (f" and {more} more intervals" if more > 0 else "")


def escape_times(ds) -> str:
    """", after 12 to 3400 forcing periods (median 250)"" for the escaped points, else ""."""
    if "escape_time" not in ds:
        return ""
    n = forcing_periods(ds, ds["escape_time"])
    n = n[np.isfinite(n)]
    if not n.size:
        return ""
    try:
        options = json.loads(ds.attrs.get("options", "{}"))
    except (TypeError, ValueError):
        options = {}
    if options.get("duration", "fixed") == "adaptive":  # the transient ends when the orbit settles
        longest = options.get("max_transient_periods")
        tail = f"; each transient runs until its orbit settles, at most {longest} periods" if longest else ""
    else:
        transient = options.get("transient_periods")
        tail = f"; the transient is {transient} periods" if transient is not None else ""
    return f", after {np.min(n):.3g} to {np.max(n):.3g} forcing periods (median {np.median(n):.3g}{tail})"


def model_params(ds, sel=None) -> dict[str, float]:
    """Every model parameter (public names; not x0, v0) at ``sel`` (dim → index) of ``ds``: a
    coordinate's value there where the parameter is one (a scanned axis, a per-branch value),
    else the fixed value in the global attributes; parameters in neither are left out."""
    out = {}
    for p in PARAMETERS:
        if p.name in ds.coords:
            c = ds.coords[p.name]
            out[p.name] = float(c.isel({d: (sel or {})[d] for d in c.dims}).values) if c.ndim else float(c.values)
        elif p.name in ds.attrs:
            out[p.name] = float(ds.attrs[p.name])
    return out


def point_of(ds, index: int, grid_var: str = "regime") -> dict | None:
    """Point ``index`` (flat, C order over ``grid_var``'s dimensions) of a scan's dataset:
    ``{"sel": dim → index, "params": model_params there, plus each variable of ``grid_var``'s
    dimensions read there}``; None when ``index`` lies outside the grid."""
    dims = ds[grid_var].dims
    shape = tuple(ds.sizes[d] for d in dims)
    if not 0 <= index < int(np.prod(shape)):
        return None
    sel = dict(zip(dims, (int(i) for i in np.unravel_index(index, shape))))
    return {"sel": sel, "params": model_params(ds, sel)}


def known_counts(ds) -> dict[str, int] | None:
    """A refined map's points by how they are known: ``computed``, ``inferred`` (from a uniform
    cell of the refinement) and ``unknown`` (not yet, while the job runs); None for other maps."""
    if COMPUTED not in ds:
        return None
    flags = np.asarray(ds[COMPUTED].values, dtype=float)  # decoded: the fill value reads NaN
    return {"computed": int(np.sum(flags == 1)), "inferred": int(np.sum(flags == 0)),
            "unknown": int(np.sum(np.isnan(flags)))}


def known_note(ds) -> str:
    """"refined map: 12.3 % of 4225 points computed, 87.7 % inferred ..." for a refined map, else ""."""
    counts = known_counts(ds)
    if counts is None:
        return ""
    total = max(1, sum(counts.values()))
    text = (f"refined map: {100.0 * counts['computed'] / total:.1f} % of {total} points computed, "
            f"{100.0 * counts['inferred'] / total:.1f} % inferred from uniform cells")
    if counts["unknown"]:
        text += f", {100.0 * counts['unknown'] / total:.1f} % not known yet"
    return text


def _scalar(ds, name) -> float:
    return float(np.asarray(ds[name].values, dtype=float)) if name in ds else float("nan")


def attractors(ds) -> dict | None:
    """A basin's attractor catalogue (:mod:`worker.kind_support.job_attractors`) as plain numbers, or None
    where the dataset has none (or its merge has not run yet): ``entries``, one dict per
    catalogued attractor (``id``, ``kind`` (regime name), ``period``, ``fraction``, ``stderr``,
    ``robust``, ``robust_stderr``, ``lle``, ``x``, ``v`` (its first representative point)),
    ``found`` (may exceed the entries), and the shares (fraction, standard error) of
    ``escaped``, ``unsettled``, ``sensitive``, with ``escaped_robust``, ``unsettled_robust``;
    ``S_b``, ``S_bb``, ``alpha``, ``alpha_stderr``, ``alpha_u95`` (NaN in a store from before it)."""
    if "attractor" not in ds or "attractors_found" not in ds:
        return None
    found = _scalar(ds, "attractors_found")
    if not np.isfinite(found):
        return None

    found = int(found)
    names = {int(r): r.name.lower() for r in Regime}
    n = min(found, ds.sizes["attractor_id"])
    col = {k: np.asarray(ds[f"attractor_{k}"].values, dtype=float)[:n] for k in
           ("kind", "period", "fraction", "fraction_stderr", "fraction_robust", "fraction_robust_stderr", "lle")}
    entries = [{"id": a, "kind": names.get(int(col["kind"][a]), "?"), "period": int(col["period"][a]),
                "fraction": col["fraction"][a], "stderr": col["fraction_stderr"][a],
                "robust": col["fraction_robust"][a], "robust_stderr": col["fraction_robust_stderr"][a],
                "lle": col["lle"][a], "x": float(np.asarray(ds["attractor_x"].values)[a, 0]),
                "v": float(np.asarray(ds["attractor_v"].values)[a, 0])} for a in range(n)]
    out = {"entries": entries, "found": found}
    for k in ("escaped", "unsettled", "sensitive"):
        out[k] = (_scalar(ds, f"{k}_fraction"), _scalar(ds, f"{k}_fraction_stderr"))
    for k in ("escaped", "unsettled"):
        out[f"{k}_robust"] = (_scalar(ds, f"{k}_fraction_robust"), _scalar(ds, f"{k}_fraction_robust_stderr"))
    out.update(S_b=_scalar(ds, "basin_entropy"), S_bb=_scalar(ds, "boundary_basin_entropy"),
               alpha=_scalar(ds, "uncertainty_exponent"), alpha_stderr=_scalar(ds, "uncertainty_exponent_stderr"),
               alpha_u95=_scalar(ds, "uncertainty_exponent_u95"))
    return out


def kind_words(kind: str, period: int) -> str:
    """An attractor's kind (its regime's flag meaning, "weakly_chaotic") and period (0:
    aperiodic) in words: "period 2", "weakly chaotic"."""
    return f"period {period}" if period > 0 else kind.replace("_", " ")


def attractor_name(entry: dict) -> str:
    """"A0: period 1" / "A2: chaotic" for a catalogue entry of :func:`attractors`."""
    return f"A{entry['id']}: {kind_words(entry['kind'], entry['period'])}"


def share_text(f: float, se: float) -> str:
    """A share and its standard error in percent, "48.2 ± 1.1 %"."""
    if not np.isfinite(f):
        return "n/a"
    if 0 < f < 1e-3:  # a handful of points: not "0.0 %"
        return f"{100 * f:.2g} ± {100 * se:.2g} %"
    return f"{100 * f:.1f} ± {100 * se:.1f} %"
