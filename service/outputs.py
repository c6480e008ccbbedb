"""The outputs every process (scan kind) has, each a reference to a resource of its job.

One table for the process descriptions (``outputs``), the execute request's ``outputs`` member
(which ids exist, which media type each has), and the results (a document of links, or
``Link`` headers). Every output is transmitted by reference only: a result is a zarr store of
up to gigabytes, read lazily by its clients; ``transmissionMode: value`` is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Output", "OUTPUTS", "TRANSMISSION", "RESULTS_REL"]

#: The one transmission mode offered (``outputTransmission`` of every process).
TRANSMISSION = "reference"

#: Link relation of a job's results (OGC API - Processes 1.0).
RESULTS_REL = "http://www.opengis.net/def/rel/ogc/1.0/results"


@dataclass(frozen=True)
class Output:
    id: str
    title: str
    media_type: str
    #: Path of the resource below ``/jobs/{jobID}/``.
    path: str
    #: Link relation in a job's results (document and ``Link`` headers).
    rel: str


OUTPUTS: dict[str, Output] = {o.id: o for o in (
    Output("zarr", "zarr v3 store (consolidated metadata) over HTTP; xarray.open_zarr(href)", "application/vnd+zarr",
           "zarr", RESULTS_REL),
    Output("netcdf", "NetCDF-4 download", "application/x-netcdf", "result.nc", "enclosure"),
    Output("plot", "PNG plot", "image/png", "plot.png", "preview"),
)}
