"""The registry of scan kinds: :data:`KINDS` maps a kind's name to its instance, one module each under :mod:`worker.kinds`.

The built-in kinds are registered here, by name. Further kinds are found through the
entry-point group ``rayduff.kinds`` (:data:`ENTRY_POINT_GROUP`), the way xarray finds its
backends: a distribution installed beside rayduff declares, e.g. in its ``pyproject.toml``::

    [project.entry-points."rayduff.kinds"]
    linear_response = "my_package.my_module:LinearResponse"

The rule: each entry point names a :class:`~worker.kind_support.base.Kind` *subclass*, which is
instantiated without arguments and registered; the entry point's name must be the kind's
:attr:`~worker.kind_support.base.Kind.name`. The group is read once, when this module is first
imported, in the service and in every dask worker process (each sees the same installed
distributions), so a kind defined in one file is validated, planned, computed, served and
plotted like a built-in one. A distribution need not be built to be found: a
``NAME.dist-info`` folder holding ``METADATA`` and ``entry_points.txt`` on the import path is
enough (tests/test_toy_kind.py).

DESIGN CHOICE: the built-in kinds are registered in this module, not through the project's own
``[project.entry-points."rayduff.kinds"]``. Entry points are read from installed metadata, which
an editable install writes once and a checkout run from ``PYTHONPATH`` has not at all: the
built-ins must exist wherever the code is importable, and a kind added to this repository is
one module plus one line below, with nothing to reinstall. Entry points are for kinds that live
outside the repository.

DESIGN CHOICE: an entry point names a class (as xarray's name a ``BackendEntrypoint``
subclass), not an instance or a module exposing ``KINDS``: one rule, the kind's state made
where it is registered, and a typo surfaces as a :class:`TypeError` naming the entry point.
"""

from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points

from rayduff_kernels.validation import InputError

from .kind_support.base import Kind
from .kinds.amplitude import Amplitude
from .kinds.attractors import Attractors
from .kinds.basin import Basin
from .kinds.bifurcation import Bifurcation
from .kinds.bifurcation_curve import BifurcationCurve
from .kinds.continuation import Continuation
from .kinds.lyapunov import Lyapunov
from .kinds.trajectory import Trajectory

__all__ = ["KINDS", "Kind", "get_kind", "register", "ENTRY_POINT_GROUP", "entry_point_kinds"]

#: The entry-point group naming further kinds (each a Kind subclass).
ENTRY_POINT_GROUP = "rayduff.kinds"

#: The built-in kinds, in the order the service lists them.
BUILT_IN = (Bifurcation, Lyapunov, Basin, Amplitude, Trajectory, Continuation, BifurcationCurve, Attractors)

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


def _kind_of(entry: EntryPoint) -> Kind:
    """The kind an entry point of :data:`ENTRY_POINT_GROUP` names (a Kind subclass, instantiated)."""
    cls = entry.load()
    if not (isinstance(cls, type) and issubclass(cls, Kind)):
        raise TypeError(f"entry point {entry.name} = {entry.value!r} (group {ENTRY_POINT_GROUP}): "
                        f"expected a Kind subclass, got {cls!r}")
    kind = cls()
    if kind.name != entry.name:
        raise ValueError(f"entry point {entry.name} = {entry.value!r} (group {ENTRY_POINT_GROUP}): "
                         f"names the kind {kind.name!r}; the entry point's name must be the kind's")
    return kind


def entry_point_kinds() -> list[Kind]:
    """The kinds the installed distributions declare in :data:`ENTRY_POINT_GROUP`, by name."""
    return [_kind_of(entry) for entry in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name)]


for _cls in BUILT_IN:
    register(_cls())

for _kind in entry_point_kinds():
    register(_kind)
