"""``rayduff serve`` refuses a bad setting with one line naming it, and exit status 2 (issue 20
item 5): no traceback, so a container's log says why once and its policy does not restart it."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from conftest import REPO


@pytest.mark.parametrize("env, args, line", [
    ({"RAYDUFF_TOKEN": "SECRET"}, [], "rayduff serve: token: must be at least 8 characters, without spaces"),
    ({"RAYDUFF_TOKEN": "has a space"}, [], "rayduff serve: token: must be at least 8 characters, without spaces"),
    ({}, ["--workers", "0"], "rayduff serve: workers: must be >= 1"),
    ({}, ["--port", "70000"], "rayduff serve: port: must be in 0..65535"),
])
def test_a_bad_setting_is_one_line_and_exit_status_2(env, args, line, tmp_path):
    out = subprocess.run([sys.executable, "-m", "rayduff.cli", "serve", "--data-dir", str(tmp_path), *args],
                         cwd=REPO, env={**os.environ, **env}, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out
    assert out.stderr.strip().splitlines() == [line], out.stderr
    assert out.stdout == ""
