"""The registry of scan kinds: :data:`KINDS` maps a kind's name to its instance, one module each.

The built-in kinds are registered here. More kinds come from modules named in the
environment variable ``RAYDUFF_KIND_MODULES`` (comma-separated importable module names), each
defining :class:`~worker.kinds.base.Kind` subclasses and calling :func:`register`, or
exposing them in a module attribute ``KINDS`` (a sequence of instances). The variable is read
when this package is first imported, in the service and in every dask worker process (they
inherit the service's environment, or get it from whoever starts them), so a kind defined in
one file is validated, planned, computed, served and plotted like a built-in one.

DESIGN CHOICE: an environment variable rather than packaging entry points, so a kind can be
added without installing anything (a test, a researcher's own module on ``PYTHONPATH``).
"""

from __future__ import annotations

import importlib
import os

from rayduff_kernels.validation import InputError

from .amplitude import Amplitude
from .attractors import Attractors
from .base import Kind
from .basin import Basin
from .bifurcation import Bifurcation
from .bifurcation_curve import BifurcationCurve
from .continuation import Continuation
from .lyapunov import Lyapunov
from .trajectory import Trajectory

__all__ = ["KINDS", "Kind", "get_kind", "register", "KIND_MODULES_ENV"]

#: Environment variable naming the modules of further kinds (comma-separated).
KIND_MODULES_ENV = "RAYDUFF_KIND_MODULES"

KINDS: dict[str, Kind] = {}


def register(kind: Kind) -> Kind:
    """Add ``kind`` to the registry under its name (a name taken by another kind is an error)."""
    if not isinstance(kind, Kind) or not kind.name:
        raise TypeError(f"register: expected a Kind instance with a name, got {kind!r}")
    other = KINDS.get(kind.name)
    if other is not None and type(other) is not type(kind):
        raise ValueError(f"kind {kind.name!r} is registered twice ({type(other).__name__}, {type(kind).__name__})")
    KINDS[kind.name] = kind
    return kind


def get_kind(name: str) -> Kind:
    """The kind called ``name``; :class:`InputError` located at ``kind`` if there is none."""
    try:
        return KINDS[name]
    except (KeyError, TypeError):
        raise InputError(("kind",), f"unknown kind {name!r}; known are {', '.join(KINDS)}", code="unknown_name") from None


for _kind in (Bifurcation(), Lyapunov(), Basin(), Amplitude(), Trajectory(), Continuation(), BifurcationCurve(),
              Attractors()):
    register(_kind)

for _module in filter(None, (m.strip() for m in os.environ.get(KIND_MODULES_ENV, "").split(","))):
    for _kind in getattr(importlib.import_module(_module), "KINDS", ()):
        register(_kind)
