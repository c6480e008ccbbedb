"""The test markers are true: a test that starts a server or cluster carries ``live``, one that runs
docker ``container``, one that drives Chromium ``browser``; a misspelt marker is an error; and the
kernel warm-up is not paid by a run that needs no kernels (docs/architecture.md, "Running the tests").

The check does not trust the conftest hook that applies the markers: a pytest subprocess collects
the suite with a small plugin of its own that reports, for each test, its markers and the source it
reaches (its function, every fixture from tests/ in its closure, and transitively the functions,
classes and strings of tests/ that those name), and the test looks for the code that starts
something in that source. It is run once more on a folder of its own where a marker is missing on
purpose, and must find it there.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

pytestmark = pytest.mark.timeout(300)

#: What starting something looks like in the tests' source, by the marker it calls for.
STARTERS = {
    "live": (r"\bServerProcess\(", r"\bLocalProcesses\(", r"\bLocalCluster\(", r"\bwait_http\(",
             r"\bExecutor\([^\n]*\)\n[^\n]*\.start\(\)", r"\buvicorn\.(run|Server)\(",
             r"\bjobqueue_cluster\("),  # service/clusters.py: a dask-jobqueue cluster starts its scheduler
    "container": (r"\b(run|Popen|_ok)\(\[?[\"']docker",),
    "browser": (r"(?i)\bchromedriver\b",),
}
FAST_LOOP = "not live and not container and not browser"

PLUGIN = r'''
"""Reports each collected test's markers and the source it reaches (see tests/test_markers.py)."""
import ast, inspect, json, os, textwrap

TESTS = os.path.realpath(os.environ["MARKER_FACTS_TESTS"])


def _ours(obj):
    try:
        return os.path.realpath(inspect.getsourcefile(obj)).startswith(TESTS + os.sep)
    except TypeError:
        return False


def _reach(obj, texts, seen):
    """obj's source, and transitively that of the functions, classes and strings of tests/ it names."""
    if id(obj) in seen:
        return
    seen.add(id(obj))
    source = inspect.getsource(obj)
    texts.append(source)
    scope = getattr(obj, "__globals__", None) or vars(inspect.getmodule(obj))
    for name in sorted({n.id for n in ast.walk(ast.parse(textwrap.dedent(source))) if isinstance(n, ast.Name)}):
        value = scope.get(name)
        if isinstance(value, str) and id(value) not in seen:
            seen.add(id(value))
            texts.append(value)
        elif (inspect.isfunction(value) or inspect.isclass(value)) and _ours(value):
            _reach(value, texts, seen)


def pytest_collection_finish(session):
    table, rows = {}, []
    for item in session.items:
        texts, seen = [], set()
        function = getattr(item, "function", None)
        if function is not None and _ours(function):
            _reach(inspect.unwrap(function), texts, seen)
        defs = item._fixtureinfo.name2fixturedefs
        for name in item.fixturenames:
            if defs.get(name) and _ours(defs[name][-1].func):
                _reach(defs[name][-1].func, texts, seen)
        rows.append({"nodeid": item.nodeid, "markers": sorted({m.name for m in item.iter_markers()}),
                     "texts": [table.setdefault(t, len(table)) for t in texts]})
    with open(os.environ["MARKER_FACTS_OUT"], "w") as f:
        json.dump({"texts": list(table), "rows": rows}, f)
'''


def collect(tmp_path: Path, tests: Path, *args: str) -> list[dict]:
    """Collect ``tests`` (with the project's pytest settings) and return each test's markers and source."""
    (tmp_path / "plugin").mkdir(exist_ok=True)
    (tmp_path / "plugin" / "marker_facts.py").write_text(PLUGIN)
    out = tmp_path / "facts.json"
    env = {**os.environ, "MARKER_FACTS_TESTS": str(tests), "MARKER_FACTS_OUT": str(out),
           "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path / "plugin"), str(REPO),
                                                       os.environ.get("PYTHONPATH")]))}
    run = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "marker_facts",
                          "-p", "no:cacheprovider", "-c", str(REPO / "pyproject.toml"), "--rootdir", str(tests.parent),
                          *args, str(tests)], cwd=tests.parent, env=env, capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    facts = json.loads(out.read_text())
    return [{**row, "texts": [facts["texts"][i] for i in row["texts"]]} for row in facts["rows"]]


def starting(row: dict) -> set[str]:
    """The markers that the code a test reaches calls for."""
    return {marker for marker, patterns in STARTERS.items()
            if any(re.search(p, text) for p in patterns for text in row["texts"])}


def missing(rows: list[dict]) -> list[str]:
    return sorted(f"{row['nodeid']}: {marker}" for row in rows for marker in starting(row) - set(row["markers"]))


@pytest.fixture(scope="module")
def suite(tmp_path_factory) -> list[dict]:
    return collect(tmp_path_factory.mktemp("markers"), REPO / "tests")


@pytest.mark.slow  # the collection of the whole suite in a subprocess (the suite fixture): 35 s measured
def test_every_test_that_starts_something_carries_its_marker(suite):
    assert len(suite) > 300
    assert missing(suite) == []
    # and no test carries one for nothing: each marked test reaches the code its marker names
    assert sorted(f"{row['nodeid']}: {m}" for row in suite for m in set(row["markers"]) & set(STARTERS)
                  if m not in starting(row)) == []
    for marker in STARTERS:  # each marker is in use, so the check above is not empty
        assert any(marker in row["markers"] for row in suite), marker


@pytest.mark.slow  # the suite fixture
def test_kernels_are_marked_where_they_run(suite):
    by_module = {}
    for row in suite:
        by_module.setdefault(row["nodeid"].split("::")[0], []).append("kernels" in row["markers"])
    assert all("kernels" in row["markers"] for row in suite if "live" in row["markers"])
    assert not any(by_module["tests/test_architecture.py"]) and not any(by_module["tests/test_client.py"])
    assert all(by_module["tests/test_kernels_api.py"]) and all(by_module["tests/test_kernel_warmup.py"])


def test_the_check_finds_a_missing_marker(tmp_path):
    tests = tmp_path / "tree" / "tests"
    tests.mkdir(parents=True)
    (tests / "conftest.py").write_text((REPO / "tests" / "conftest.py").read_text())
    (tests / "test_planted.py").write_text((REPO / "tests" / "planted_markers.py").read_text())
    rows = collect(tmp_path, tests)
    assert missing(rows) == ["tests/test_planted.py::test_docker: container",
                             "tests/test_planted.py::test_in_its_body_through_a_helper: live",
                             "tests/test_planted.py::test_through_an_unmarked_fixture: live"]
    fast = collect(tmp_path, tests, "-m", FAST_LOOP)  # the marked ones are out of the fast loop
    assert {row["nodeid"].split("::")[1] for row in fast} == {
        "test_through_an_unmarked_fixture", "test_in_its_body_through_a_helper", "test_docker", "test_pure"}


def test_a_misspelt_marker_is_an_error(tmp_path):
    (tmp_path / "test_typo.py").write_text("import pytest\n\n\n@pytest.mark.lvie\ndef test_x():\n    pass\n")
    run = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                          "-c", str(REPO / "pyproject.toml"), "--rootdir", str(tmp_path), str(tmp_path)],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode != 0 and "'lvie' not found in `markers` configuration option" in run.stdout + run.stderr


def test_a_run_that_needs_no_kernels_compiles_none(tmp_path):
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "tests/test_architecture.py::test_every_module_opens_with_a_sentence_saying_what_it_holds"],
                         cwd=REPO, env={**os.environ, "NUMBA_CACHE_DIR": str(cache)}, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stdout[-3000:]
    assert list(cache.iterdir()) == []  # the session warm-up would have written the kernels here
