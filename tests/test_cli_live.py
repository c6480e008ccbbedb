"""The ``rayduff`` sub-commands against a live server: submit, status, list, wait, plot,
download, cancel, and a bad request whose problem detail reaches stderr with a non-zero exit.

Most calls go through an argparse parser built exactly as service/cli.py builds it (every module of
service.commands registers itself), in-process so they are quick; one runs the real ``rayduff``
entry point in a subprocess.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import subprocess
import sys

import pytest

import service.commands

MINE = ("submit", "status", "list", "wait", "cancel", "download", "plot", "paper")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rayduff")
    sub = p.add_subparsers(dest="command", required=True)
    names = {m.name for m in pkgutil.iter_modules(service.commands.__path__)}
    for name in MINE:
        assert name in names
        importlib.import_module(f"service.commands.{name}").register(sub)
    return p


@pytest.fixture
def cli(live_server, capsys):
    def run(*argv):
        args = parser().parse_args([*argv, "--url", live_server])
        code = args.func(args)
        out, err = capsys.readouterr()
        return code, out, err

    return run


def test_submit_wait_status_list_plot_download(cli, tmp_path):
    code, out, err = cli("submit", "bifurcation", "F=0:10:4", "Omega=1", "-o", "transient_periods=10",
                         "-o", "periods=10", "-o", "samples=5", "-o", "check=none")
    assert code == 0, err
    job = out.strip()
    assert job
    code, out, err = cli("wait", job)
    assert code == 0, err
    assert "successful" in out and "%" in err  # the progress bar went to stderr
    code, out, _ = cli("status", job)
    assert code == 0 and job in out and "successful" in out
    code, out, _ = cli("status", job, "--json")
    assert '"successful"' in out
    code, out, _ = cli("list")
    assert code == 0 and job in out
    png = tmp_path / "b.png"
    assert cli("plot", job, "-o", str(png))[0] == 0 and png.read_bytes()[:4] == b"\x89PNG"
    local = tmp_path / "local.png"
    assert cli("plot", job, "-o", str(local), "--local")[0] == 0 and local.stat().st_size > 1000
    nc = tmp_path / "b.nc"
    assert cli("download", job, "-o", str(nc))[0] == 0 and nc.stat().st_size > 0


def test_submit_with_wait_and_plot(cli, tmp_path):
    png = tmp_path / "t.png"
    code, out, err = cli("submit", "trajectory", "F=5,10", "-o", "transient_periods=5", "-o", "periods=3",
                         "--wait", "--plot", str(png))
    assert code == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_cancel(cli):
    code, out, err = cli("submit", "basin", "x0=-2:2:40", "v0=-2:2:40", "-o", "transient_periods=2000",
                         "-o", "periods=2000", "-o", "check=none")
    assert code == 0, err
    job = out.strip()
    code, out, err = cli("cancel", job)
    assert code == 0, err
    assert "dismissed" in out
    code, out, err = cli("wait", job, "--no-progress")
    assert code == 1 and "dismissed" in err


def test_bad_request_reaches_stderr(cli):
    code, out, err = cli("submit", "lyapunov", "F=0:1:3", "Omega=-1")
    assert code != 0 and out == ""
    assert "Omega" in err and "error" in err
    code, out, err = cli("submit", "lyapunov", "F=0:1:3", "-o", "no_such_option=3")
    assert code != 0 and "no_such_option" in err
    code, out, err = cli("status", "no-such-job")
    assert code != 0 and "404" in err
    code, out, err = cli("submit", "lyapunov", "F=0:1")
    assert code == 2 and "START:STOP:NUM" in err


def test_the_rayduff_entry_point(live_server):
    pytest.importorskip("service.cli", reason="service/cli.py (the other engineer's) not there yet")
    env = {**os.environ, "RAYDUFF_URL": live_server}
    r = subprocess.run([sys.executable, "-c", "import sys; from service.cli import main; sys.exit(main())",
                        "submit", "lyapunov", "F=0:1:3", "Omega=-1"], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode != 0 and "Omega" in r.stderr
    r = subprocess.run([sys.executable, "-c", "import sys; from service.cli import main; sys.exit(main())", "list"],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
