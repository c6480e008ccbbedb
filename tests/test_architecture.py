"""The layers are kept by a test, not by memory: import-linter's contracts (pyproject.toml), the
import graph read from the AST, and ``import rayduff`` staying light.

* ``rayduff`` (the user package) and ``service`` (the server) each above ``worker``, ``worker``
  above ``rayduff_kernels``; ``rayduff`` never imports ``service`` except ``rayduff serve``,
  which starts it (the documented exception, docs/architecture.md);
* no import circles among the modules of any package (``acyclic_siblings``, annotations-only
  imports under ``TYPE_CHECKING`` counted);
* no import circle at all in the graph of every module of the four packages, read from their
  AST with every import counted: at the top, under ``TYPE_CHECKING`` and inside function
  bodies (import-linter 2.18 has no whole-graph ``acyclic`` contract);
* at most :data:`MAX_DEFERRED` imports of the project's own modules inside function bodies
  outside ``rayduff/``, each with its reason on the line (a deliberate deferral of a heavy
  dependency, never a dodged circle);
* neither the service nor a worker loads matplotlib until a plot is drawn.

The checks are shown to bite: a copy of the packages with one back-import added (the worker
importing the server, the kernels importing the worker, the client importing the server, a
circle inside the worker, one closed inside a function body, one closed under
``TYPE_CHECKING``) breaks them.
"""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

pytestmark = pytest.mark.timeout(300)

PACKAGES = ("rayduff", "service", "worker", "rayduff_kernels")

#: The most function-local imports of the project's own modules allowed outside ``rayduff/``.
MAX_DEFERRED = 5


def _modules(root: Path) -> dict[str, tuple[Path, bool]]:
    """Every module of :data:`PACKAGES` under ``root``: its dotted name → (file, is a package)."""
    found = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            found[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return found


def _imported(node: ast.Import | ast.ImportFrom, module: str, is_package: bool, modules) -> set[str]:
    """The project modules one import statement of ``module`` names (a name imported from a
    package that is a module of its own counts as that module; anything else as the package)."""
    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    if isinstance(node, ast.Import):
        return {m for m in (known(a.name) for a in node.names) if m}
    source = node.module or ""
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        source = ".".join(base[:len(base) - node.level + 1] + ([source] if source else []))
    names = (f"{source}.{a.name}" for a in node.names)
    return {m for m in (n if n in modules else known(source) for n in names) if m}


def import_graph(root: Path) -> dict[str, set[str]]:
    """Every module of the four packages under ``root`` → the project modules it imports, from
    its AST: every import statement anywhere in it (at the top, under ``TYPE_CHECKING``, in a
    function body) counts."""
    modules = _modules(root)
    graph = {}
    for module, (path, is_package) in modules.items():
        nodes = (n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, (ast.Import, ast.ImportFrom)))
        graph[module] = set().union(*(_imported(n, module, is_package, modules) for n in nodes)) - {module}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one module (each an import
    circle), by Tarjan's algorithm (iterative, so a long chain cannot overflow the stack)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, successors = work[-1]
            for nxt in successors:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph.get(nxt, ())))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def deferred_imports(root: Path) -> list[tuple[str, int, str]]:
    """The imports of the project's own modules inside function bodies, outside ``rayduff/``:
    (file, line, the source line)."""
    modules = _modules(root)
    found = []
    for module, (path, is_package) in modules.items():
        if module.split(".")[0] == "rayduff":
            continue
        lines = path.read_text().splitlines()
        for fn in ast.walk(ast.parse("\n".join(lines))):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)) and _imported(node, module, is_package, modules):
                    found.append((str(path.relative_to(root)), node.lineno, lines[node.end_lineno - 1]))
    return sorted(set(found))


def lint(root) -> subprocess.CompletedProcess:
    """``lint-imports`` with the project's contracts, on the packages under ``root``."""
    code = "import sys; from importlinter.cli import lint_imports; sys.exit(lint_imports(no_cache=True, no_logo=True))"
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True,
                          timeout=240)


def _copy_packages(tmp_path: Path) -> None:
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")


def test_the_import_contracts_are_kept():
    out = lint(REPO)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "2 kept, 0 broken" in out.stdout, out.stdout


@pytest.mark.parametrize("module, line, broken", [
    ("worker/grid.py", "import service.app", "Layers"),
    ("rayduff_kernels/rhs.py", "import worker.spec", "Layers"),
    ("rayduff/client.py", "import service.ledger", "Layers"),
    ("worker/chunking.py", "import worker.planning", "No import circles"),
    ("worker/kind_support/plotting.py", "def _kinds():\n    from worker.registry import KINDS\n    return KINDS",
     "No import circles"),
    ("worker/refinement.py", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from worker.kind_support.base import Kind",
     "No import circles"),
])
def test_a_back_import_breaks_a_contract(tmp_path, module, line, broken):
    _copy_packages(tmp_path)
    target = tmp_path / module
    target.write_text(target.read_text() + f"\n{line}  # a deliberate back-import\n")
    out = lint(tmp_path)
    assert out.returncode != 0, out.stdout
    assert "1 broken" in out.stdout, out.stdout
    summary = " ".join(out.stdout.split())  # contract names wrap across lines
    assert re.search(re.escape(broken) + r"[^.]*? BROKEN", summary), out.stdout


def test_the_import_graph_has_no_circle():
    graph = import_graph(REPO)
    assert {"worker.registry", "worker.kind_support.base", "worker.refinement", "rayduff.cli"} <= set(graph)
    assert "worker.kind_support.base" in graph["worker.kinds.lyapunov"]
    assert circles(graph) == []


@pytest.mark.parametrize("module, back_import, closed", [
    # a function-local back-import: the figure helpers reaching up into the registry
    ("worker/kind_support/plotting.py", "def _kinds():\n    from worker.registry import KINDS\n\n    return KINDS\n",
     {"worker.kind_support.plotting", "worker.registry"}),
    # an annotations-only back-import: the refinement naming the kinds' base
    ("worker/refinement.py", "from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n"
                             "    from .kind_support.base import Kind\n",
     {"worker.refinement", "worker.kind_support.base"}),
])
def test_the_circle_check_finds_a_deferred_back_import(tmp_path, module, back_import, closed):
    _copy_packages(tmp_path)
    target = tmp_path / module
    target.write_text(target.read_text() + "\n\n" + back_import)
    found = circles(import_graph(tmp_path))
    assert len(found) == 1 and closed <= set(found[0]), found
    # and on an in-memory graph: a two-module circle, a chain, a self-import left out
    assert circles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert circles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_at_most_five_function_local_project_imports_outside_rayduff_each_with_its_reason():
    deferred = deferred_imports(REPO)
    assert len(deferred) <= MAX_DEFERRED, deferred
    unexplained = [d for d in deferred if not d[2].partition("#")[2].strip()]
    assert not unexplained, f"a deferred import says why on its line: {unexplained}"


def test_the_counter_of_deferred_imports_sees_one(tmp_path):
    _copy_packages(tmp_path)
    target = tmp_path / "worker/grid.py"
    target.write_text(target.read_text() + "\n\ndef _late():\n    from .chunking import chunk_grid\n\n    return chunk_grid\n")
    added = sorted(set(deferred_imports(tmp_path)) - set(deferred_imports(REPO)))
    assert [(f, line) for f, _, line in added] == [("worker/grid.py", "    from .chunking import chunk_grid")]


def test_the_service_and_a_worker_load_no_matplotlib_until_a_plot_is_drawn():
    code = ("import json, sys; import service.app, worker.tasks, worker.figures; "
            "print(json.dumps('matplotlib' in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) is False


def test_import_rayduff_loads_no_numerics_nor_server():
    code = ("import json, sys; import rayduff; "
            "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    loaded = set(json.loads(out.stdout))
    assert "rayduff" in loaded
    assert not loaded & {"numba", "dask", "distributed", "fastapi", "service"}, sorted(loaded)


def test_every_module_opens_with_a_sentence_saying_what_it_holds():
    missing = []
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            doc = ast.get_docstring(ast.parse(path.read_text()))
            first = (doc or "").split("\n\n")[0].strip()
            if not first or not first.endswith((".", ":")):
                missing.append(str(path.relative_to(REPO)))
    assert not missing, f"modules without an opening sentence: {missing}"
