"""The scan kinds, one module each; :data:`KINDS` maps a kind's name to its instance."""

from __future__ import annotations

from .amplitude import Amplitude
from .base import Kind
from .basin import Basin
from .bifurcation import Bifurcation
from .lyapunov import Lyapunov
from .trajectory import Trajectory

__all__ = ["KINDS", "Kind", "get_kind"]

KINDS: dict[str, Kind] = {k.name: k for k in (Bifurcation(), Lyapunov(), Basin(), Amplitude(), Trajectory())}


def get_kind(name: str) -> Kind:
    """The kind called ``name``; ``ValueError("kind: ...")`` if there is none."""
    try:
        return KINDS[name]
    except (KeyError, TypeError):
        raise ValueError(f"kind: unknown kind {name!r}; known are {', '.join(KINDS)}") from None
