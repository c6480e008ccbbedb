"""Numba code-generation settings the kernels rely on; imported before anything compiles.

The fast-math flags every kernel compiles with (:data:`FASTMATH`), and the vector width.

DESIGN CHOICE: LLVM tunes recent Intel server cores (Skylake-SP through Emerald Rapids) with
"prefer-256-bit", so it vectorises with 4-wide AVX2 registers even where AVX-512 exists; gcc
-O3 -march=native uses 8-wide registers there. The lockstep RK4 loop is pure arithmetic on
independent lanes and runs ~1.7x faster 8-wide (measured: benchmarks/kernels.py). Where the
host has AVX-512 and the user has not chosen features themselves (NUMBA_CPU_FEATURES), we
keep the host's features and drop only the 256-bit preference. Numba's on-disk cache is keyed
by CPU name and features, so cached code always matches the setting.
"""

from __future__ import annotations

import os

__all__ = ["FASTMATH"]

#: The fast-math flags of every kernel.
#: DESIGN CHOICE: ``{"contract"}`` lets LLVM fuse multiply-adds (as gcc -O3 does for the C
#: reference) but allows no reassociation, so results stay deterministic.
FASTMATH = {"contract"}


def _configure() -> None:
    if os.environ.get("NUMBA_CPU_FEATURES") or os.environ.get("RAYDUFF_KEEP_NUMBA_FEATURES"):
        return
    try:
        import llvmlite.binding as llvm
        from numba.core import config

        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # pragma: no cover - exotic llvmlite builds: keep numba's defaults
        return
    if "+avx512f" not in features.split(","):
        return
    config.CPU_FEATURES = features + ",-prefer-256-bit"


_configure()
