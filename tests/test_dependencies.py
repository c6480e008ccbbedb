"""Every third-party module the installed packages import at run time comes from a distribution
named directly in ``[project] dependencies`` of pyproject.toml (not only through another one).

The packages are the ones setuptools installs (``[tool.setuptools.packages.find] include``);
each of their modules is parsed and every ``import`` read, at any depth (imports inside
functions count: they run when the function does). Skipped: ``if TYPE_CHECKING:`` blocks and
imports guarded by ``except ImportError`` (optional by construction). An imported top-level
module is mapped to the distributions that provide it through ``importlib.metadata``.

This is what a bare ``pip install .`` relies on: the dependency a module imports must be
installed by the project itself, or the service dies at start-up on a fresh machine
(issue 13: scipy was a test extra while ``rayduff_kernels.harmonic_balance`` imported it).
"""

from __future__ import annotations

import ast
import fnmatch
import re
import sys
import tomllib
from importlib import metadata

from conftest import REPO

PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_name(req: str) -> str:
    return _norm(re.split(r"[\s\[<>=!~;(]", req.strip(), maxsplit=1)[0])


def _installed_packages() -> list[str]:
    patterns = PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"]
    tops = [p.name for p in REPO.iterdir() if (p / "__init__.py").is_file()]
    return sorted(t for t in tops if any(fnmatch.fnmatch(t, pat) for pat in patterns))


def _guarded(parents) -> bool:
    for p in parents:
        if isinstance(p, ast.If) and "TYPE_CHECKING" in ast.unparse(p.test):
            return True
        if isinstance(p, ast.Try):
            for h in p.handlers:
                if h.type is not None and re.search(r"\b(ImportError|ModuleNotFoundError)\b", ast.unparse(h.type)):
                    return True
    return False


def runtime_imports() -> dict[str, list[str]]:
    """Top-level module → where it is imported (``file:line``), third-party modules only."""
    local = set(_installed_packages())
    found: dict[str, list[str]] = {}
    for pkg in sorted(local):
        for path in sorted((REPO / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(), str(path))
            stack = [(tree, ())]
            while stack:
                node, parents = stack.pop()
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                for name in names:
                    top = name.split(".")[0]
                    if top in sys.stdlib_module_names or top in local or _guarded(parents):
                        continue
                    found.setdefault(top, []).append(f"{path.relative_to(REPO)}:{node.lineno}")
                for child in ast.iter_child_nodes(node):
                    stack.append((child, parents + (node,)))
    return found


def test_the_installed_packages_are_found():
    # the walk below must see the packages a user gets, or it proves nothing
    assert {"rayduff_kernels", "worker", "service"} <= set(_installed_packages())
    assert "numpy" in runtime_imports()


def test_every_runtime_import_is_a_direct_dependency():
    declared = {_requirement_name(r) for r in PYPROJECT["project"]["dependencies"]}
    owners = {m: {_norm(d) for d in ds} for m, ds in metadata.packages_distributions().items()}
    missing = {}
    for module, where in runtime_imports().items():
        dists = owners.get(module, {_norm(module)})
        if not dists & declared:
            missing[module] = (sorted(dists), where[:3])
    assert not missing, (
        "imported at run time but not named in [project] dependencies (a bare 'pip install .' "
        f"would not install them): {missing}"
    )


def test_test_only_tools_stay_out_of_the_runtime_dependencies():
    # the reverse mistake: a test tool shipped to every user
    declared = {_requirement_name(r) for r in PYPROJECT["project"]["dependencies"]}
    assert not declared & {"pytest", "pytest-timeout", "moto", "schemathesis"}
