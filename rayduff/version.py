"""The installed rayduff distribution's version, read from its package metadata."""

from __future__ import annotations

from importlib import metadata

__all__ = ["__version__", "version"]


def version() -> str:
    """The version of the installed ``rayduff`` distribution (its package metadata)."""
    try:
        return metadata.version("rayduff")
    except metadata.PackageNotFoundError:
        return "unknown (the rayduff package is not installed; run from a source tree)"


__version__ = version()
