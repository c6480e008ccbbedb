"""The kernels' numba cache is keyed by their sources: an edit of any kernel file moves it, and
the folders of other sources unused for a week are removed.

numba checks a cached function against its own file only, while the function holds the code of
every function it calls; these tests show that a change of another file (the period loop that
the runners call) gives every kernel a new, empty cache directory (rayduff_kernels._numba_setup).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import rayduff_kernels
from rayduff_kernels._numba_setup import prune_stale_caches

PACKAGE = Path(rayduff_kernels.__file__).resolve().parent

_PROBE = ("import rayduff_kernels.adaptive_runner as a; from numba.core import config; "
          "print(config.CACHE_DIR); print(a._run_adaptive_group._cache._cache_path)")


def _cache_paths(root: Path, env_dir: str | None) -> tuple[str, str]:
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(root), "HOME": str(root)}
    if env_dir:
        env["NUMBA_CACHE_DIR"] = env_dir
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True,
                         cwd=root)
    config_dir, function_dir = out.stdout.split()
    return config_dir, function_dir


def test_an_edit_of_the_period_loop_moves_the_runners_cache(tmp_path):
    copy = tmp_path / "src"
    shutil.copytree(PACKAGE, copy / "rayduff_kernels", ignore=shutil.ignore_patterns("__pycache__"))
    parent = str(tmp_path / "numba")
    before_dir, before_fn = _cache_paths(copy, parent)
    assert Path(before_dir).parent == Path(parent)
    assert before_fn.startswith(before_dir)  # the runner's entries are under the keyed directory

    loop = copy / "rayduff_kernels" / "period_runner.py"
    original = loop.read_text()
    loop.write_text(original + "\n# an edit that changes no code\n")
    edited_dir, edited_fn = _cache_paths(copy, parent)
    assert edited_dir != before_dir and edited_fn != before_fn
    assert Path(edited_dir).parent == Path(parent)

    loop.write_text(original)
    assert _cache_paths(copy, parent) == (before_dir, before_fn)  # the same sources find their cache again


def test_without_numba_cache_dir_the_cache_is_beside_the_sources(tmp_path):
    copy = tmp_path / "src"
    shutil.copytree(PACKAGE, copy / "rayduff_kernels", ignore=shutil.ignore_patterns("__pycache__"))
    config_dir, function_dir = _cache_paths(copy, None)
    assert Path(config_dir).parent == copy / "rayduff_kernels" / "__pycache__"
    assert Path(config_dir).name.startswith("rayduff-kernels-")
    assert function_dir.startswith(config_dir)


def test_cache_folders_of_other_sources_unused_for_a_week_are_removed(tmp_path):
    current = tmp_path / "rayduff-kernels-0123456789abcdef"
    current.mkdir()
    old = tmp_path / "rayduff-kernels-fedcba9876543210"
    recent = tmp_path / "rayduff-kernels-00000000000000ff"
    other = tmp_path / "rayduff-kernels-not-a-digest"
    for path in (old, recent, other):
        path.mkdir()
        (path / "entry.nbi").write_bytes(b"x")
    week_and_a_day = time.time() - 8 * 86400
    for path in (old, other, current):
        os.utime(path, (week_and_a_day, week_and_a_day))
    removed = prune_stale_caches(str(current))
    assert removed == [str(old)]
    assert not old.exists()
    assert current.is_dir() and recent.is_dir() and other.is_dir()  # its own, a recent one, a foreign name
    assert prune_stale_caches(str(tmp_path / "absent" / "rayduff-kernels-0123456789abcdef")) == []
