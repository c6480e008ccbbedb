"""Benchmarks that measure what they say (issue 20 item 4): every job a service benchmark times
is computed, never served from the result cache (service/result_cache.py).

* live: benchmarks/_harness.py's ``submit`` twice with one request, on the session's live server:
  both computed (chunk rows of their own in the ledger). In the same test, what the check guards
  against: the request without ``fresh`` (``_post``, and ``submit`` with its ``fresh`` patched
  out) is served from the cache, and the harness raises ``ServedFromCache`` on it;
* the timed functions of scaling.py and refine.py, each run twice on one request: computed both times;
* static (ast): no benchmark POSTs past the harness's ``submit``, ``submit`` sends
  ``with_fresh(inputs)`` through ``_post`` (the one POST) and checks the answer, and every
  benchmark that submits checks each job's end (``wait`` or ``check_computed``).
"""

from __future__ import annotations

import ast
import importlib.util
import sys

import httpx
import pytest

from conftest import REPO
from ledger_rows import chunk_rows

pytestmark = pytest.mark.timeout(300)

BENCH = REPO / "benchmarks"
sys.path.insert(0, str(BENCH))  # the benchmarks import the harness as `_harness`, as when run as scripts
import _harness as H  # noqa: E402


def tiny(x0: float) -> dict:
    """A two-point Lyapunov curve of a few periods (well under a second); ``x0`` makes it a
    request no other test makes, so the first one is computed."""
    return {"params": {"x0": x0}, "axes": {"F": {"values": [0.5, 1.0]}},
            "options": {"duration": "fixed", "transient_periods": 2, "periods": 4}}


def assert_computed(data_dir, info: dict) -> None:
    """``info`` is the statusInfo of a job that computed every one of its chunks."""
    assert info["status"] == "successful" and "servedFrom" not in info, info
    assert info["chunks"] > 0 and info["chunksDone"] == info["chunks"], info
    rows = chunk_rows(data_dir, info["jobID"])
    assert len(rows) == info["chunks"] and all(r["computations"] == 1 for r in rows), rows


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", BENCH / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_harness_computes_a_repeated_request_each_time(live_server_process, monkeypatch):
    srv = live_server_process
    inputs = tiny(0.4321)
    with httpx.Client(base_url=srv.url, timeout=60) as c:
        first = H.wait(c, H.submit(c, "lyapunov", inputs))
        assert_computed(srv.data_dir, first)

        # what the harness guards against: the same request without fresh is served from the
        # first one's stored result, computing nothing, and the harness's check raises on it
        plain = H._post(c, "lyapunov", inputs).json()
        assert plain["status"] == "successful" and plain["servedFrom"] == first["jobID"], plain
        assert chunk_rows(srv.data_dir, plain["jobID"]) == []
        with pytest.raises(H.ServedFromCache, match=first["jobID"]):
            H.check_computed(plain)
        with pytest.raises(H.ServedFromCache):
            H.wait(c, plain["jobID"])
        with monkeypatch.context() as m:  # a submit that forgot fresh fails loudly
            m.setattr(H, "with_fresh", lambda given: given)
            with pytest.raises(H.ServedFromCache):
                H.submit(c, "lyapunov", inputs)

        # through the harness, the same request again: computed, and again
        for _ in range(2):
            again = H.wait(c, H.submit(c, "lyapunov", inputs))
            assert again["jobID"] not in (first["jobID"], plain["jobID"])
            assert_computed(srv.data_dir, again)


def test_the_benchmarks_timed_jobs_are_computed_when_repeated(live_server_process):
    srv = live_server_process
    scaling, refine = load("scaling"), load("refine")
    inputs = tiny(0.5432)
    infos = [scaling.run_service(srv, inputs)[1] for _ in range(2)]
    infos += [httpx.get(f"{srv.url}/jobs/{refine.run_job(srv, 'lyapunov', inputs, 120)['job']}").json()
              for _ in range(2)]
    assert len({info["jobID"] for info in infos}) == 4
    for info in infos:
        assert_computed(srv.data_dir, info)


# ---------------------------------------------------------------------- static
def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    """Calls of a plain name or of an attribute ``name``."""
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and (getattr(n.func, "id", None) == name or getattr(n.func, "attr", None) == name)]


def _function(tree: ast.Module, name: str) -> ast.FunctionDef:
    [fn] = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name]
    return fn


#: The harness's functions that submit (each through _post, with fresh, checked).
ENTRIES = ("submit", "submit_sync")


def test_every_submission_goes_through_the_harness_fresh_path():
    harness = ast.parse((BENCH / "_harness.py").read_text())
    # the one POST is _post's; only submit and submit_sync call _post, each on with_fresh(inputs),
    # and check the answer
    posts = [n for n in ast.walk(harness) if isinstance(n, ast.FunctionDef) and _calls(n, "post")]
    assert [fn.name for fn in posts] == ["_post"]
    callers = [n.name for n in ast.walk(harness) if isinstance(n, ast.FunctionDef) and _calls(n, "_post")]
    assert callers == list(ENTRIES)
    for entry in ENTRIES:
        submit = _function(harness, entry)
        [call] = _calls(submit, "_post")
        assert isinstance(call.args[2], ast.Call) and call.args[2].func.id == "with_fresh"
        assert any(call in ast.walk(outer) for outer in _calls(submit, "check_computed"))
    assert _calls(_function(harness, "wait"), "check_computed")

    scripts = sorted(p for p in BENCH.glob("*.py") if p.name != "_harness.py")
    assert {"scaling.py", "load.py", "refine.py", "fig15_basin.py"} <= {p.name for p in scripts}
    for path in scripts:
        tree = ast.parse(path.read_text())
        where = path.name
        for node in ast.walk(tree):
            # no request of its own: no POST (or any method given by name), no execution URL
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                assert node.func.attr not in ("post", "put", "patch", "request", "stream", "send"), \
                    f"{where}:{node.lineno}: {ast.unparse(node.func)} bypasses _harness.submit"
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                assert "/execution" not in node.value, f"{where}:{node.lineno}: an execution URL of its own"
            # nor the harness's unchecked POST, nor a submit or with_fresh of its own
            if isinstance(node, (ast.Name, ast.Attribute)):
                assert getattr(node, "id", getattr(node, "attr", None)) != "_post", f"{where}:{node.lineno}"
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                assert node.name not in (*ENTRIES, "with_fresh", "check_computed"), f"{where}:{node.lineno}"
            if isinstance(node, ast.Assign):
                names = {t.id for t in node.targets if isinstance(t, ast.Name)}
                assert not names & {*ENTRIES, "with_fresh", "check_computed"}, f"{where}:{node.lineno}"
        for entry in ENTRIES:
            if _calls(tree, entry):
                imported = {a.asname or a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                            and n.module == "_harness" for a in n.names}
                assert entry in imported, f"{where}: {entry} is not the harness's"
                assert _calls(tree, "wait") or _calls(tree, "check_computed"), \
                    f"{where}: submits jobs but never checks how one ended"


def test_check_computed_knows_a_served_job_by_each_sign():
    computed = {"jobID": "a", "status": "successful", "chunks": 3, "chunksDone": 3, "links": []}
    assert H.check_computed(computed) is computed
    assert H.check_computed({**computed, "status": "running", "chunksDone": 1})
    for served in ({**computed, "servedFrom": "b"},
                   {**computed, "links": [{"rel": "via", "href": "http://127.0.0.1/jobs/b"}]},
                   {**computed, "chunksDone": 0}):
        with pytest.raises(H.ServedFromCache):
            H.check_computed(served)
