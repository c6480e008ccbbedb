"""The dataset template of a job: coordinates, attributes, data variables not yet computed.

Written once by the service (:meth:`worker.store.JobStore.write_template`, metadata and
coordinates only); the tasks fill the data variables chunk by chunk. Data variables are
chunked in zarr as the :class:`~worker.planning.Plan` says along the grid dimensions and whole
along the trailing ones. Every data variable has its dtype's reserved fill value
(:func:`rayduff_kernels.types.fill_value`) as zarr ``fill_value`` and CF ``_FillValue``, so a
chunk not yet written reads as missing (NaN once xarray decodes it), never as a value; the
global attribute ``job_status`` is ``"running"`` until the service rewrites it when the job
ends (:meth:`worker.store.JobStore.mark_finished`).
"""

from __future__ import annotations

import datetime as _dt
import json
import platform
from importlib import metadata
from typing import Any

import dask.array as da
import numpy as np
import xarray as xr

from rayduff_kernels.model import EQUATION
from rayduff_kernels.types import fill_value

from .planning import Plan, plan as make_plan
from .store import JOB_STATUS, RUNNING

__all__ = ["build_template", "software_versions", "regions", "estimate_bytes"]

_PACKAGES = ("rayduff", "numpy", "numba", "scipy", "xarray", "zarr", "dask", "distributed", "fastapi")


def software_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def _dims(spec, the_plan: Plan) -> dict[str, int]:
    kind = spec.kind_obj
    return {**dict(zip(the_plan.dims, the_plan.shape)), **kind.trailing_dims(spec)}


def build_template(spec, job_id: str, *, created: str | None = None, the_plan: Plan | None = None) -> xr.Dataset:
    """The job's dataset with dask zeros as data (nothing is computed or stored in memory); each
    data variable's zarr chunks (the plan's) are its ``encoding["chunks"]``, its reserved fill
    value its ``encoding["fill_value"]`` (zarr's) and ``encoding["_FillValue"]`` (CF's)."""
    kind = spec.kind_obj
    the_plan = the_plan or make_plan(spec)
    sizes = _dims(spec, the_plan)
    chunk_of = {**the_plan.chunk_sizes()}
    data_vars = {}
    for var in kind.variables(spec):
        shape = tuple(sizes[d] for d in var.dims)
        chunks = tuple(chunk_of.get(d, sizes[d]) for d in var.dims)
        # DESIGN CHOICE: one dask chunk per variable, the zarr chunks set as its encoding: the
        # template's dask graph is only ever built (to_zarr(compute=False)), never computed,
        # and with a dask chunk per zarr chunk its cost grew with the chunk count: a Lyapunov
        # map of 2400 chunks took 2.1 s to write as a template, now 0.12 s (as 24 chunks do)
        data = da.zeros(shape, chunks=shape or (), dtype=np.dtype(var.dtype))
        fill = fill_value(var.dtype)
        attrs = dict(var.attrs)
        if var.name == kind.marker:
            attrs.setdefault("comment", "written last in each chunk: where this is missing, the point is not "
                                        "computed yet")
        data_vars[var.name] = xr.Variable(var.dims, data, attrs,
                                          encoding={"chunks": chunks, "fill_value": fill, "_FillValue": fill})
    coords = {name: (dims, np.asarray(values), dict(attrs)) for name, (dims, values, attrs) in kind.coords(spec).items()}
    created = created or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    versions = software_versions()
    attrs: dict[str, Any] = {
        "title": f"rayduff {kind.name} scan",
        "kind": kind.name,
        "job_id": job_id,
        **{name: value for name, value in spec.fixed.items()},
        "request": spec.dumps(),
        "options": json.dumps(spec.options, sort_keys=True),
        "software_versions": json.dumps(versions, sort_keys=True),
        "created": created,
        "Conventions": "CF-1.10",
        "history": f"{created} rayduff {versions.get('rayduff', '?')}: {kind.name} job {job_id}",
        "source": "rayduff_kernels (modified Rayleigh-Duffing oscillator)",
        JOB_STATUS: RUNNING,
        **kind.attrs(spec),
    }
    if kind.scan_options:
        # the exact options the kernels ran each point with (a kind's fixed ones included): what
        # re-running one point of the job needs (a continuation seeded from a map's point)
        attrs["scan_options"] = json.dumps(spec.scan_options.as_dict(), sort_keys=True)

    attrs["equation"] = EQUATION
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def regions(spec, block: dict[str, slice]) -> dict[str, tuple[slice, ...]]:
    """Variable name → the explicit slices of ``block`` (trailing dims whole)."""
    kind = spec.kind_obj
    trailing = kind.trailing_dims(spec)
    out = {}
    for var in kind.variables(spec):
        out[var.name] = tuple(block[d] if d in block else slice(0, trailing[d]) for d in var.dims)
    return out


def estimate_bytes(spec) -> int:
    """Bytes the job's data variables take uncompressed (checked against the service's limit)."""
    kind = spec.kind_obj
    sizes = {**kind.grid_dims(spec), **kind.trailing_dims(spec)}
    total = 0
    for var in kind.variables(spec):
        n = 1
        for d in var.dims:
            n *= sizes[d]
        total += n * np.dtype(var.dtype).itemsize
    return total
