"""Figure dispatch: a job's dataset drawn by its own kind (``ds.attrs["kind"]``, through the registry), optionally with an overlay, as a Figure or PNG bytes.

The server's ``plot.png`` route and the user package (``rayduff plot``, the paper's figures)
draw with this code, so a plot is the same wherever it is made. A kind draws its figure
(:meth:`worker.kind_support.base.Kind.plot`) with the helpers of
:mod:`worker.kind_support.plotting`; an overlay (another job's branches or bifurcation curves
over the plot) is checked by :func:`worker.kind_support.branches.check_overlay` first.

DESIGN CHOICE: this module sits above the kinds and the registry (it is the one place that
looks a kind up to draw it), so nothing below reaches up into the registry; matplotlib is
imported only inside :func:`render`, where a PNG is written, as in the plot helpers.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

from rayduff_kernels.validation import InputError

from .kind_support.branches import check_overlay
from .registry import KINDS

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["figure", "render"]


def figure(ds: "xr.Dataset", overlay: "xr.Dataset | None" = None) -> "Figure":
    """The figure for ``ds``, drawn by its kind (``ds.attrs["kind"]``), with ``overlay``
    (another job's dataset) drawn over it where the kind takes it; ``InputError`` for a kind
    that is not registered or draws no plot, or an overlay it does not take (at ``overlay``)."""
    kind = KINDS.get(ds.attrs.get("kind"))
    if kind is None:
        raise InputError(("kind",), f"no plot for {ds.attrs.get('kind')!r}; known are {', '.join(KINDS)}",
                         code="unknown_name", quote=True)
    if overlay is None:
        return kind.plot(ds)
    check_overlay(kind, ds, overlay)
    return kind.plot(ds, overlay=overlay)


def render(ds: "xr.Dataset", dpi: int = 110, overlay: "xr.Dataset | None" = None) -> bytes:
    """PNG bytes of :func:`figure` (``ds`` and ``overlay`` are loaded into memory first)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # matplotlib only where a plot is drawn

    load = (lambda d: d.load() if hasattr(d, "load") else d)
    fig = figure(load(ds), None if overlay is None else load(overlay))
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
