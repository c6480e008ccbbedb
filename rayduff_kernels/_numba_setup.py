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
import re
import shutil
import time
from pathlib import Path

from numba.core import config

__all__ = ["FASTMATH", "sources_digest", "cache_dir", "prune_stale_caches", "STALE_CACHE_DAYS"]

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


#: A cache folder of other sources (:func:`cache_dir`) unchanged for this many days is removed.
STALE_CACHE_DAYS = 7
_DIGEST_DIR = re.compile(r"rayduff-kernels-[0-9a-f]{16}")


def prune_stale_caches(current: str, max_age_days: float = STALE_CACHE_DAYS) -> list[str]:
    """Remove the other ``rayduff-kernels-<digest>`` folders beside ``current`` (the cache of these
    sources, kept) in which numba wrote nothing for ``max_age_days``; returns the removed paths.

    DESIGN CHOICE: every edit or upgrade of the kernels starts a new folder (about 20 MB of
    compiled code) and leaves the old one, so a developer's checkout grew by one per edit. Not
    every other folder goes at once: a process of another version may still be running, and it
    reads its folder whenever a kernel is first called. Numba writes a folder's files when it
    compiles into it, which sets the folder's time; a process of those sources that only reads
    it does not, so after a week unused it is removed, and such a process, were it still
    running, would compile that kernel again (slower, not wrong). Names of any other form, and
    folders that cannot be removed, are left alone."""
    parent = Path(current).parent
    keep = Path(current).name
    horizon = time.time() - max_age_days * 86400.0
    removed = []
    try:
        entries = list(parent.iterdir())
    except OSError:  # no cache folder yet, or not readable: nothing to prune
        return removed
    for path in entries:
        if path.name == keep or not _DIGEST_DIR.fullmatch(path.name) or not path.is_dir():
            continue
        try:
            if path.stat().st_mtime >= horizon:
                continue
            shutil.rmtree(path)
        except OSError:
            continue
        removed.append(str(path))
    return removed


def _configure_cache() -> None:
    # numba reads config.CACHE_DIR when each cached function is decorated: this module is
    # imported by every kernel module before its first decorator runs
    config.CACHE_DIR = cache_dir(os.environ.get("NUMBA_CACHE_DIR") or None)
    prune_stale_caches(config.CACHE_DIR)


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
