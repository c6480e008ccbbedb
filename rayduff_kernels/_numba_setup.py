"""Numba code-generation settings the kernels rely on; imported before anything compiles.

The fast-math flags every kernel compiles with (:data:`FASTMATH`), and the vector width.

DESIGN CHOICE: LLVM tunes recent Intel server cores (Skylake-SP through Emerald Rapids) with
"prefer-256-bit", so it vectorises with 4-wide AVX2 registers even where AVX-512 exists; gcc
-O3 -march=native uses 8-wide registers there. The lockstep RK4 loop is pure arithmetic on
independent lanes and runs ~1.7x faster 8-wide (measured: benchmarks/kernels.py). Where the
host has AVX-512 and the user has not chosen features themselves (NUMBA_CPU_FEATURES), we
keep the host's features and drop only the 256-bit preference. Numba's on-disk cache is keyed
by CPU name and features, so cached code always matches the setting.

Where the on-disk cache lives (:func:`cache_dir`): under a directory named for a digest of this
package's sources.

DESIGN CHOICE: numba checks a cached function against its own source file only, yet a cached
function holds the code of every function it calls, from whatever file. After an edit of
``period_runner.py`` (or an upgrade that changes it), ``adaptive_runner``'s cached entries kept
running the old period loop, unnoticed: issue 20's scaling benchmark timed last week's kernels
that way. With the digest in the path, any change of the kernels' sources starts an empty
cache. The user's NUMBA_CACHE_DIR (the container's, a test's empty one) is kept as the parent.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import config

__all__ = ["FASTMATH", "sources_digest", "cache_dir"]

#: The fast-math flags of every kernel.
#: DESIGN CHOICE: ``{"contract"}`` lets LLVM fuse multiply-adds (as gcc -O3 does for the C
#: reference) but allows no reassociation, so results stay deterministic.
FASTMATH = {"contract"}


_PACKAGE = Path(__file__).resolve().parent


def sources_digest() -> str:
    """SHA-256 (its first 16 hex digits) of this package's source files, names and contents."""
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        data = path.read_bytes()
        h.update(f"{path.relative_to(_PACKAGE).as_posix()}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()[:16]


def cache_dir(parent: str | None = None) -> str:
    """The numba cache directory of these sources: ``rayduff-kernels-<digest>`` under ``parent``,
    by default the user's NUMBA_CACHE_DIR, else this package's ``__pycache__`` where it is
    writable (numba's own default place), else ``~/.cache/rayduff``."""
    if not parent:
        parent = str(_PACKAGE / "__pycache__")
        if not os.access(_PACKAGE, os.W_OK) and not os.access(parent, os.W_OK):
            parent = str(Path.home() / ".cache" / "rayduff")
    return os.path.join(parent, "rayduff-kernels-" + sources_digest())


def _configure_cache() -> None:
    # numba reads config.CACHE_DIR when each cached function is decorated: this module is
    # imported by every kernel module before its first decorator runs
    config.CACHE_DIR = cache_dir(os.environ.get("NUMBA_CACHE_DIR") or None)


def _configure() -> None:
    if os.environ.get("NUMBA_CPU_FEATURES") or os.environ.get("RAYDUFF_KEEP_NUMBA_FEATURES"):
        return
    try:
        import llvmlite.binding as llvm

        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # pragma: no cover - exotic llvmlite builds: keep numba's defaults
        return
    if "+avx512f" not in features.split(","):
        return
    config.CPU_FEATURES = features + ",-prefer-256-bit"


_configure()
_configure_cache()
