"""What the kinds built on the continuation engine share: the followed parameter, its range and the seeds as inputs, the engine's options, one task per branch, and the seeds made into periodic orbits in the worker.

A request of such a kind (``continuation``, ``bifurcation_curve``) names the model parameter
to follow (``parameter``), its range (``range``: [lo, hi]) and one or more ``seeds``, each one
branch (one dask task: the plan's chunks run along the kind's branch dimension). A seed is

* ``{"from": "harmonic_balance", "solution": k, "value": v}``: the true orbit near harmonic
  balance's solution k (smallest amplitude first, the amplitude kind's branch index) at
  parameter = v;
* ``{"from": "state", "x": .., "v": .., "period": p, "value": v}``: the period-p orbit
  Newton-corrected from that state at t = 0 (mod T);
* ``{"from": "job", "job": ID, "point": i}``: point i (flat index, C order over the job's
  axes) of a finished scan whose orbit settled as periodic there: a bifurcation scan (its
  stroboscopic samples, regime and period), or a map without samples (a lyapunov map, a basin:
  the point re-run with the map's ``scan_options``, :func:`rerun_point`); checked at submission,
  where the service knows the job (:meth:`OrbitKind.check_references`), and read from that
  job's store by the worker.

Every seed may give ``params`` of its own (a family: several values of another parameter, one
branch each) and a ``direction`` (+1: the parameter increasing first). The branch's other
parameters are the request's ``params`` (else the model's defaults); a job's point must have
the same ones.
"""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

import numpy as np

from rayduff_kernels.continuation import (ContinuationOptions, harmonic_balance_states, seed_from_harmonic_balance,
                                          seed_from_samples, seed_from_state)
from rayduff_kernels.model import DEFAULTS, PARAMETERS, get_field
from rayduff_kernels.options import ScanOptions
from rayduff_kernels.scan import simulate
from rayduff_kernels.types import MAX_PERIOD, fill_value
from rayduff_kernels.validation import InputError, Option

from ..axes import public_field
from .base import CHUNK_OPTION, Kind, KindInput, Variable, axis_attrs
from .reading import model_params, point_of

__all__ = ["OrbitKind", "values_input", "located_variables", "pack_located", "CONTINUABLE", "SEED_SOURCES", "STOP_REASONS", "engine_options", "branch_params", "seed_orbit",
           "parameter_input", "range_input", "option_input", "choice_option", "SEEDS", "pad", "flags"]

#: The parameters a branch can be followed in (the model's; initial conditions mean nothing to an orbit).
CONTINUABLE = tuple(p.name for p in PARAMETERS)
#: Most seeds (branches) in one job.
MAX_SEEDS = 64
#: Where a seed comes from, as stored (the ``seed_source`` flag's meanings, in code order).
SEED_SOURCES = ("harmonic_balance", "state", "job")
#: Why a branch (or one end of a curve) stopped: the engine's reasons, then ``seed_failed``
#: (no periodic orbit could be corrected from the seed: the branch has no points) and
#: ``no_bifurcation`` (a curve's seed branch has no bifurcation of the kind asked for).
STOP_REASONS = ("bound", "max_points", "step_too_small", "escaped", "closed_loop", "bifurcation", "invalid",
                "seed_failed", "no_bifurcation")


def flags(meanings: tuple[str, ...]) -> dict[str, Any]:
    """CF flag attributes of an int8 code 0, 1, ... with these meanings."""
    return {"flag_values": list(range(len(meanings))), "flag_meanings": " ".join(meanings)}


def choice_option(name: str, description: str, choices) -> Option:
    return Option(name, "string", None, description, choices=tuple(choices))


def option_input(option: Option, title: str, check=None, schema=None) -> KindInput:
    """A kind input that is one :class:`Option` (its check and its JSON schema)."""
    return KindInput(option.name, title, option.description, schema or option.json_schema(),
                     check or (lambda value, loc: option.check(value, loc)))


def parameter_input(name: str = "parameter", what: str = "the model parameter the orbits are followed in") -> KindInput:
    return option_input(choice_option(name, what, CONTINUABLE), "continued parameter")


_BOUND = Option("range", "number", None, "an end of the range")


def _check_range(value, loc) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise InputError(loc, f"must be two numbers [lo, hi], got {value!r}")
    lo, hi = (_BOUND.check(v, loc + (k,)) for k, v in enumerate(value))
    if not lo < hi:
        raise InputError(loc, f"must have lo < hi, got [{lo}, {hi}]", code="out_of_range")
    return [lo, hi]


def range_input(name: str = "range", what: str = "the continued parameter") -> KindInput:
    schema = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2,
              "description": f"[lo, hi]: the range of {what}; a branch stops where it leaves it (a last point on the end)"}
    return KindInput(name, f"range of {what}", schema["description"], schema, _check_range)


_VALUE = Option("values", "number", None, "a value at which points are located")
MAX_VALUES = 64


def _check_values(value, loc) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) > MAX_VALUES:
        raise InputError(loc, f"must be a list of at most {MAX_VALUES} numbers")
    return [_VALUE.check(v, loc + (k,)) for k, v in enumerate(value)]


def values_input(what: str) -> KindInput:
    """``values``: values of ``what`` at which every crossing of a branch (curve) is located exactly."""
    schema = {"type": "array", "items": {"type": "number"}, "maxItems": MAX_VALUES, "default": [],
              "description": f"values of {what} at which every crossing of each branch is located exactly "
                             "(stored along the located dimension, at most 4 crossings per value)"}
    return KindInput("values", f"values of {what} to locate", schema["description"], schema, _check_values,
                     required=False, default=[])


def located_variables(dim: str, names: tuple[str, ...]) -> list:
    """The variables of the located points along (``dim``, located): each of ``names`` (the
    continued parameters there, the requested one first), the orbit's state and multipliers."""
    out = [Variable(f"located_{n}", (dim, "located"), "float64",
                    {"long_name": f"{n} at the located point" + (" (a requested value)" if k == 0 else ""), "units": "1"})
           for k, n in enumerate(names)]
    out += [Variable(f"located_{n}", (dim, "located"), "float64", {"long_name": f"orbit {n} at t = 0 (mod T) there",
                                                                   "units": "1"}) for n in ("x", "v")]
    out += [Variable(f"located_multiplier_{part}", (dim, "located", "multiplier"), "float64",
                     {"long_name": f"Floquet multipliers there, {part} part", "units": "1"}) for part in ("real", "imag")]
    return out


def pack_located(points, size: int, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The engine's points at requested values (``values_found``) as the arrays of
    :func:`located_variables` (padded to ``size``)."""
    points = list(points)[:size]
    cols = {f"located_{names[0]}": [p.value for p in points],
            **{f"located_{n}": [p.params[n] for p in points] for n in names[1:]},
            "located_x": [p.x for p in points], "located_v": [p.v for p in points]}
    out = {k: pad(np.asarray(v, dtype=np.float64), size, "float64") for k, v in cols.items()}
    mult = np.array([p.multipliers for p in points], dtype=np.complex128).reshape(len(points), 2)
    out["located_multiplier_real"] = pad(mult.real, size, "float64")
    out["located_multiplier_imag"] = pad(mult.imag, size, "float64")
    return out


# ---------------------------------------------------------------------- seeds
_FROM = choice_option("from", "where the seed comes from: harmonic_balance, state or job", SEED_SOURCES)
_MEMBERS = {
    "solution": Option("solution", "integer", 0, "index of the harmonic-balance solution at the seed's parameters, "
                       "smallest amplitude first (the amplitude kind's branch index)", minimum=0, maximum=63),
    "value": Option("value", "number", None, "the continued parameter at the seed (default: its value in params, "
                    "else the model's default)"),
    "x": Option("x", "number", None, "displacement x at t = 0 (mod T)"),
    "v": Option("v", "number", None, "velocity x' at t = 0 (mod T)"),
    "period": Option("period", "integer", 1, "period of the orbit in forcing periods", minimum=1, maximum=MAX_PERIOD),
    "job": Option("job", "string", None, "id of a finished scan whose point settled as periodic (a bifurcation "
                  "scan: stroboscopic samples, regime, period)"),
    "point": Option("point", "integer", None, "the point's flat index in that job's grid (C order over its axes)",
                    minimum=0, maximum=10**9),
    "direction": Option("direction", "integer", 1, "+1: the parameter increasing first, -1: decreasing",
                        minimum=-1, maximum=1),
}
#: Per source: the members it takes and those it requires (``params`` and ``direction`` always allowed).
_FORMS = {"harmonic_balance": (("solution", "value"), ()), "state": (("x", "v", "period", "value"), ("x", "v")),
          "job": (("job", "point"), ("job", "point"))}


def _check_seed(value, loc) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise InputError(loc, "must be an object with 'from' (harmonic_balance, state or job) and its members")
    if "from" not in value:
        raise InputError(loc + ("from",), "required", missing=True)
    src = _FROM.check(value["from"], loc + ("from",))
    takes, needs = _FORMS[src]
    out: dict[str, Any] = {"from": src}
    for name in value:
        if name not in takes + ("from", "params", "direction"):
            raise InputError(loc + (name,), f"not a member of a {src} seed; it takes "
                                            f"{', '.join(takes + ('params', 'direction'))}", code="not_allowed")
    for name in takes + ("direction",):
        opt = _MEMBERS[name]
        if name in value:
            out[name] = opt.check(value[name], loc + (name,))
        elif name in needs:
            raise InputError(loc + (name,), "required", missing=True)
        elif opt.default is not None:
            out[name] = opt.default
    if out["direction"] == 0:
        raise InputError(loc + ("direction",), "must be +1 or -1, got 0")
    params = value.get("params", {})
    if not isinstance(params, Mapping):
        raise InputError(loc + ("params",), "must be an object of model parameters")
    out["params"] = {}
    for name, v in params.items():
        field = public_field(loc + ("params", name), name, list_known=True)
        if field.name not in CONTINUABLE:
            raise InputError(loc + ("params", name), "an initial condition means nothing to a periodic orbit",
                             code="not_allowed")
        out["params"][name] = field.option.check(v, loc + ("params", name))
    return out


def _check_seeds(value, loc) -> list[dict[str, Any]]:
    if not isinstance(value, (list, tuple)) or not 1 <= len(value) <= MAX_SEEDS:
        raise InputError(loc, f"must be a list of 1 to {MAX_SEEDS} seeds")
    return [_check_seed(v, loc + (i,)) for i, v in enumerate(value)]


def _seed_schema() -> dict[str, Any]:
    params = {"type": "object", "description": "model parameters of this branch (a family member)",
              "properties": {p.name: p.option.json_schema() for p in PARAMETERS}, "additionalProperties": False}
    forms = []
    for src, (takes, needs) in _FORMS.items():
        props = {"from": {"type": "string", "enum": [src]}, **{n: _MEMBERS[n].json_schema() for n in takes},
                 "params": params, "direction": {**_MEMBERS["direction"].json_schema(), "enum": [-1, 1]}}
        forms.append({"type": "object", "title": f"{src} seed", "required": ["from", *needs], "properties": props,
                      "additionalProperties": False})
    return {"type": "array", "minItems": 1, "maxItems": MAX_SEEDS, "items": {"oneOf": forms},
            "description": "where each branch starts (one branch, one task each)"}


SEEDS = KindInput("seeds", "seeds", "where each branch starts: a harmonic-balance solution, an explicit state, or a "
                  "finished job's periodic point; one branch (one task) each", _seed_schema(), _check_seeds)


def pad(values: np.ndarray, length: int, dtype: str) -> np.ndarray:
    """``values`` (first axis the points) padded with ``dtype``'s reserved fill value to ``length``."""
    values = np.asarray(values)
    out = np.full((length,) + values.shape[1:], fill_value(dtype), dtype=dtype)
    out[:values.shape[0]] = values
    return out


def engine_options(options: Mapping[str, Any]) -> ContinuationOptions:
    """The engine's :class:`ContinuationOptions` from a kind's resolved options (its fields' own
    checks across fields, located at ``options``)."""
    try:
        return ContinuationOptions.from_mapping({name: options[name] for name in ContinuationOptions.options()})
    except InputError as exc:
        raise exc.within("options") from None


def branch_params(spec, i: int) -> dict[str, float]:
    """Every model parameter of branch ``i``: the request's (else the defaults), the seed's own
    ``params``, and the continued parameter at the seed's ``value`` (a job's seed: NaN until
    its point is read)."""
    seed = spec.kind_inputs["seeds"][i]
    name = spec.kind_inputs["parameter"]
    out = {n: float(spec.params.get(n, DEFAULTS[n])) for n in CONTINUABLE}
    out.update(seed["params"])
    out[name] = float(seed.get("value", math.nan))
    return out


def seed_orbit(spec, i: int, options: ContinuationOptions, open_job=None):
    """The engine's :class:`~rayduff_kernels.continuation.Seed` of branch ``i`` (``ValueError``
    where none can be corrected; a job's seed is read through ``open_job``)."""
    seed = spec.kind_inputs["seeds"][i]
    params = branch_params(spec, i)
    if seed["from"] == "harmonic_balance":
        return seed_from_harmonic_balance(params, seed["solution"], options)
    if seed["from"] == "state":
        return seed_from_state(params, seed["x"], seed["v"], seed["period"], options)
    ds = open_job(seed["job"])
    point = point_of(ds, seed["point"])
    params[spec.kind_inputs["parameter"]] = point["params"][spec.kind_inputs["parameter"]]
    at = ds.isel(point["sel"])
    period = int(at["period"].values)
    if has_samples(ds):
        return seed_from_samples(params, at["x"].values, at["v"].values, period, options)
    x, v = rerun_point(ds, point["sel"], period)
    return seed_from_state(params, x, v, period, options)


def has_samples(ds) -> bool:
    """Whether a scan's dataset keeps each point's stroboscopic samples (a bifurcation scan)."""
    return "x" in ds and "v" in ds and "sample" in ds["x"].dims


def rerun_point(ds, sel: Mapping[str, int], period: int) -> tuple[float, float]:
    """The last strobe point of a map's point (a lyapunov map, a basin: no samples stored),
    re-run by :func:`rayduff_kernels.simulate` at its parameters and initial condition with the
    map's own scan options (its ``scan_options`` attribute): a point's outputs depend on its own
    inputs only, bit for bit, so this is the orbit the map classified there. ``ValueError``
    where the re-run does not settle as that period."""
    values = dict(model_params(ds, sel))
    for name in ("x0", "v0"):
        c = ds.coords.get(name)
        values[name] = float(c.isel({d: sel[d] for d in c.dims}).values) if c is not None else float(ds.attrs[name])
    out = simulate({k: np.array([v]) for k, v in values.items()},
                   ScanOptions.from_mapping(json.loads(ds.attrs["scan_options"])))
    if int(out["regime"][0]) != 1 or int(out["period"][0]) != period:
        raise ValueError(f"point: re-run, the orbit settled as regime {int(out['regime'][0])}, period "
                         f"{int(out['period'][0])}, not the map's period {period}")
    x, v = out["tail"][0, -1]
    return float(x), float(v)


class OrbitKind(Kind):
    """Base of the kinds that follow periodic orbits from seeds: inputs, options, one branch per
    task along :attr:`dim`, per-branch coordinates, the job references of its seeds."""

    min_axes = max_axes = 0
    axis_names = ()
    reads_jobs = True
    #: The grid dimension: one seed, one task each.
    dim = "branch"
    #: The engine's options, offered as they are (their Option specifications), then the kind's own.
    extra_options = tuple(ContinuationOptions.options().values()) + (
        Option("max_bifurcations", "integer", 32, "most bifurcation points stored per branch (their number is stored "
               "too)", minimum=1, maximum=1000),
        Option("max_period", "integer", 8, "largest period (forcing periods) of a seed's orbit; the stored strobe "
               "points per point", minimum=1, maximum=64),
        CHUNK_OPTION.renamed("chunk_points", default=1, maximum=MAX_SEEDS,
                             description="branches per chunk (dask task and zarr chunk); changes how the work is "
                                         "split, never the result"),
    )
    inputs = (parameter_input(), range_input(), SEEDS)

    def adjust_defaults(self, resolved, given):
        engine_options(resolved)  # the engine's checks across its options (ds_min <= ds_max)

    def check_inputs(self, own, params, options):
        name = own["parameter"]
        spec_ranges = [("range", name)] + self.other_ranges(own)
        for key, par in spec_ranges:
            opt = get_field(par).option
            for k, bound in enumerate(own[key]):
                opt.check(bound, (key, k))
        lo, hi = own["range"]
        for i, seed in enumerate(own["seeds"]):
            loc = ("seeds", i)
            for par in self.continued_in(own):
                if par in seed["params"]:
                    raise InputError(loc + ("params", par), "is continued by this job; set the seed's value instead"
                                     if par == name else "is continued by this job; it cannot be a seed's parameter",
                                     code="conflict")
            if seed["from"] == "job":
                continue
            if "value" not in seed:
                seed["value"] = float(params.get(name, DEFAULTS[name]))
            if not lo <= seed["value"] <= hi:
                raise InputError(loc + ("value",), f"the seed's {name} = {seed['value']} lies outside the range "
                                                  f"[{lo}, {hi}]", code="out_of_range")
            if seed["from"] == "state" and seed["period"] > options["max_period"]:
                raise InputError(loc + ("period",), f"must be <= options.max_period ({options['max_period']})",
                                 code="out_of_range")
            if seed["from"] == "harmonic_balance":
                at = {n: float(params.get(n, DEFAULTS[n])) for n in CONTINUABLE}
                at.update(seed["params"])
                at[name] = seed["value"]
                try:
                    n = len(harmonic_balance_states(at))
                except ValueError as exc:  # the kernels' own refusal of these parameters
                    raise InputError(loc + ("params",), str(exc)) from None
                if seed["solution"] >= n:
                    raise InputError(loc + ("solution",), f"there are {n} harmonic-balance solutions at the seed's "
                                                          f"parameters ({name} = {seed['value']}), numbered from 0",
                                     code="out_of_range")

    def other_ranges(self, own) -> list[tuple[str, str]]:
        """(input, parameter) of the ranges beside ``range`` (a curve's second parameter)."""
        return []

    def continued_in(self, own) -> tuple[str, ...]:
        """The parameters the job's branches vary along themselves (``own``: its own inputs)."""
        return (own["parameter"],)

    def check_references(self, spec, open_job):
        """A job's seed: the job exists and succeeded, its point exists and settled as periodic
        (regime 1, a period up to ``max_period``), with stroboscopic samples to start from, and
        has this branch's parameters."""
        name = spec.kind_inputs["parameter"]
        lo, hi = spec.kind_inputs["range"]
        for i, seed in enumerate(spec.kind_inputs["seeds"]):
            if seed["from"] != "job":
                continue
            loc = ("seeds", i)
            ds = open_job(loc + ("job",), seed["job"])
            # a point's orbit comes from its stroboscopic samples (a bifurcation scan) or from
            # re-running the point with the map's own options (a lyapunov map, a basin)
            if "regime" not in ds or "period" not in ds or not (has_samples(ds) or "scan_options" in ds.attrs):
                raise InputError(loc + ("job",), f"job {seed['job']} is a {ds.attrs.get('kind')} scan, without "
                                                 "regime and period per point and either stroboscopic samples (a "
                                                 "bifurcation scan) or the scan options to re-run a point (a lyapunov "
                                                 "map, a basin)", code="not_allowed")
            point = point_of(ds, seed["point"])
            if point is None:
                raise InputError(loc + ("point",), f"job {seed['job']} has {ds['regime'].size} points, numbered from 0",
                                 code="out_of_range")
            at = ds[["regime", "period"]].isel(point["sel"]).load()
            regime, period = float(at["regime"].values), float(at["period"].values)
            where = ", ".join(f"{k} = {v:g}" for k, v in point["params"].items() if k in ds.dims)
            if regime != 1:
                raise InputError(loc + ("point",), f"the orbit at point {seed['point']} ({where}) did not settle as "
                                                   f"periodic (regime {regime:g}: 0 escaped, 2 quasiperiodic, 3 chaotic)",
                                 code="not_allowed")
            if not 1 <= period <= spec.options["max_period"]:
                raise InputError(loc + ("point",), f"the orbit at point {seed['point']} has period {period:g}; "
                                                   f"options.max_period is {spec.options['max_period']}", code="out_of_range")
            mine = branch_params(spec, i)
            for par, value in point["params"].items():
                if par != name and not math.isclose(value, mine[par], rel_tol=1e-12, abs_tol=1e-15):
                    raise InputError(loc + ("point",), f"the point's {par} = {value:g} is not this branch's "
                                                       f"{par} = {mine[par]:g} (give it in params, or in the seed's params)",
                                     code="conflict")
            if not lo <= point["params"][name] <= hi:
                raise InputError(loc + ("point",), f"the point's {name} = {point['params'][name]:g} lies outside the "
                                                   f"range [{lo}, {hi}]", code="out_of_range")

    def varied(self, spec):
        own = spec.kind_inputs
        family = [n for n in CONTINUABLE if any(n in s["params"] for s in own["seeds"])]
        return tuple(dict.fromkeys(self.continued_in(own) + tuple(family) + ("x0", "v0")))

    def attrs(self, spec):
        own = spec.kind_inputs
        return {"parameter": own["parameter"], "parameter_min": own["range"][0], "parameter_max": own["range"][1]}

    def grid_dims(self, spec):
        return {self.dim: len(spec.kind_inputs["seeds"])}

    def coords(self, spec):
        """The branch number, the seed's source and value, and every parameter that differs
        between branches (a family), on the branch dimension."""
        own = spec.kind_inputs
        seeds = own["seeds"]
        d = self.dim
        out = {d: ((d,), np.arange(len(seeds), dtype=np.int64), {"long_name": f"{d} number (one seed each)"}),
               "seed_source": ((d,), np.array([SEED_SOURCES.index(s["from"]) for s in seeds], dtype=np.int8),
                               {"long_name": "where the branch's seed comes from", **flags(SEED_SOURCES)}),
               "seed_value": ((d,), np.array([s.get("value", np.nan) for s in seeds], dtype=np.float64),
                              {**axis_attrs(own["parameter"]),
                               "long_name": f"{own['parameter']} at the seed (NaN: a job's point, read by the worker)"})}
        for name in self.varied(spec):
            if name in CONTINUABLE and name not in self.continued_in(own):
                values = [branch_params(spec, i)[name] for i in range(len(seeds))]
                out[name] = ((d,), np.array(values, dtype=np.float64), axis_attrs(name))
        return out

    def branches_of(self, block) -> range:
        sl = block[self.dim]
        return range(sl.start, sl.stop)

    def compute_block(self, spec, block, should_stop, open_job=None):
        """Each branch of the block by :meth:`compute_branch`, stacked along the branch dimension."""
        options = engine_options(spec.options)
        rows = []
        for i in self.branches_of(block):
            if should_stop():
                return None
            try:
                seed = seed_orbit(spec, i, options, open_job)
            except (ValueError, OSError, KeyError) as exc:
                seed = exc  # no orbit to follow: the branch says so (seed_failed), the others go on
            rows.append(self.compute_branch(spec, i, seed, options))
        return {k: np.stack([r[k] for r in rows], axis=0) for k in rows[0]}

    def compute_branch(self, spec, i: int, seed, options: ContinuationOptions) -> dict[str, np.ndarray]:
        raise NotImplementedError
