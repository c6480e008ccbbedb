"""The layers are kept by a test, not by memory: import-linter's contracts (pyproject.toml), and
``import rayduff`` staying light.

* ``rayduff`` (the user package) and ``service`` (the server) each above ``worker``, ``worker``
  above ``rayduff_kernels``; ``rayduff`` never imports ``service`` except ``rayduff serve``,
  which starts it (the documented exception, docs/architecture.md);
* no import circles among the modules of any package (``acyclic_siblings``).

The contracts are shown to bite: a copy of the packages with one back-import added (the worker
importing the server, the kernels importing the worker, the client importing the server, a
circle inside the worker) breaks them.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys

import pytest

from conftest import REPO

pytestmark = pytest.mark.timeout(300)

PACKAGES = ("rayduff", "service", "worker", "rayduff_kernels")


def lint(root) -> subprocess.CompletedProcess:
    """``lint-imports`` with the project's contracts, on the packages under ``root``."""
    code = "import sys; from importlinter.cli import lint_imports; sys.exit(lint_imports(no_cache=True, no_logo=True))"
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True,
                          timeout=240)


def test_the_import_contracts_are_kept():
    out = lint(REPO)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "2 kept, 0 broken" in out.stdout, out.stdout


@pytest.mark.parametrize("module, line, broken", [
    ("worker/grid.py", "import service.app", "Layers"),
    ("rayduff_kernels/rhs.py", "import worker.spec", "Layers"),
    ("rayduff/client.py", "import service.ledger", "Layers"),
    ("worker/chunking.py", "import worker.planning", "No import circles"),
])
def test_a_back_import_breaks_a_contract(tmp_path, module, line, broken):
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / module
    target.write_text(target.read_text() + f"\n{line}  # a deliberate back-import\n")
    out = lint(tmp_path)
    assert out.returncode != 0, out.stdout
    assert "1 broken" in out.stdout, out.stdout
    summary = " ".join(out.stdout.split())  # contract names wrap across lines
    assert re.search(re.escape(broken) + r"[^.]*? BROKEN", summary), out.stdout


def test_import_rayduff_loads_no_numerics_nor_server():
    code = ("import json, sys; import rayduff; "
            "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    loaded = set(json.loads(out.stdout))
    assert "rayduff" in loaded
    assert not loaded & {"numba", "dask", "distributed", "fastapi", "service"}, sorted(loaded)


def test_every_module_opens_with_a_sentence_saying_what_it_holds():
    import ast

    missing = []
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            doc = ast.get_docstring(ast.parse(path.read_text()))
            first = (doc or "").split("\n\n")[0].strip()
            if not first or not first.endswith((".", ":")):
                missing.append(str(path.relative_to(REPO)))
    assert not missing, f"modules without an opening sentence: {missing}"
