"""The README's Python example runs as written, through the user-facing package, against a live server."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from conftest import REPO

pytestmark = pytest.mark.timeout(400)


def python_examples() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (REPO / "README.md").read_text(), flags=re.S)


def test_the_readme_python_example_runs(live_server, tmp_path):
    examples = python_examples()
    assert examples and "import rayduff" in examples[0]
    code = examples[0].replace("http://127.0.0.1:8000", live_server)
    # headless: the example ends with ds.lle.plot(), which draws with pyplot
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(REPO)}  # this checkout, however installed
    out = subprocess.run([sys.executable, "-c", code + "\nprint('lle', ds.lle.shape)"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=360)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "lle (60, 30)" in out.stdout, out.stdout
