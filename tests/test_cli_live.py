"""The ``rayduff`` sub-commands against a live server: submit, status, list, wait, plot,
download, cancel (which asks, or needs --yes), and a bad request whose problem detail reaches
stderr with a non-zero exit; one meaning per flag across the commands, and ``--version``.

Most calls go through an argparse parser built exactly as rayduff/cli.py builds it (every module of
rayduff.commands registers itself), in-process so they are quick; one runs the real ``rayduff``
entry point in a subprocess.
"""

from __future__ import annotations

import argparse
import importlib
import io
import os
import pkgutil
import subprocess
import sys

import httpx
import pytest

import rayduff.commands

MINE = ("submit", "status", "list", "wait", "cancel", "download", "plot", "paper")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rayduff")
    sub = p.add_subparsers(dest="command", required=True)
    names = {m.name for m in pkgutil.iter_modules(rayduff.commands.__path__)}
    for name in MINE:
        assert name in names
        importlib.import_module(f"rayduff.commands.{name}").register(sub)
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
    code, out, err = cli("submit", "bifurcation", "F=0:10:4", "Omega=1", "-O", "transient_periods=10",
                         "--option", "periods=10", "-O", "samples=5", "-O", "check=none")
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
    code, out, err = cli("submit", "trajectory", "F=5,10", "-O", "transient_periods=5", "-O", "periods=3",
                         "--wait", "--plot", str(png))
    assert code == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG"


class Terminal(io.StringIO):
    """stdin as a terminal on which the user types ``text``."""

    def isatty(self) -> bool:
        return True


def test_cancel_says_it_deletes_and_asks(cli, live_server, monkeypatch):
    code, out, err = cli("submit", "basin", "x0=-2:2:40", "v0=-2:2:40", "-O", "transient_periods=2000",
                         "-O", "periods=2000", "-O", "check=none")
    assert code == 0, err
    job = out.strip()

    def status():
        return httpx.get(f"{live_server}/jobs/{job}", timeout=30).json()["status"]

    # not a terminal (a script, a pipe) and no --yes: refused, nothing dismissed
    monkeypatch.setattr(sys, "stdin", io.StringIO("y\n"))
    code, out, err = cli("cancel", job)
    assert code == 2 and out == "" and "deleted" in err and "--yes" in err and "not a terminal" in err
    assert status() in ("accepted", "running")
    # a terminal: it says what it deletes and asks; anything but yes keeps the job
    monkeypatch.setattr(sys, "stdin", Terminal("n\n"))
    code, out, err = cli("cancel", job)
    assert code == 1 and "deleted" in err and "[y/N]" in err and "nothing dismissed" in err
    assert status() in ("accepted", "running")
    monkeypatch.setattr(sys, "stdin", Terminal("y\n"))
    code, out, err = cli("cancel", job)
    assert code == 0, err
    assert "dismissed" in out and status() == "dismissed"
    code, out, err = cli("wait", job, "--no-progress")
    assert code == 1 and "dismissed" in err


def test_cancel_yes_does_not_ask(cli, monkeypatch):
    code, out, err = cli("submit", "basin", "x0=-2:2:40", "v0=-2:2:40", "-O", "transient_periods=2000",
                         "-O", "periods=2000", "-O", "check=none")
    assert code == 0, err
    job = out.strip()
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))  # nothing to read: it must not ask
    code, out, err = cli("cancel", "--yes", job)
    assert code == 0, err
    assert "dismissed" in out and "[y/N]" not in err


def _option_meanings() -> dict[str, set[tuple[str, str]]]:
    """Every option string of every sub-command of the real parser → {(dest, command)}."""
    from rayduff.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    found: dict[str, set[tuple[str, str]]] = {}
    for name, p in sub.choices.items():
        for action in p._actions:
            for flag in action.option_strings:
                found.setdefault(flag, set()).add((action.dest, name))
    return found


def test_one_meaning_per_flag():
    found = _option_meanings()
    for flag, uses in found.items():
        dests = {d for d, _ in uses}
        if flag == "--token":  # the service's bearer token: serve requires it, the others send it
            assert dests == {"token", "server_token"}, uses
            continue
        assert len(dests) == 1, (flag, uses)
    assert {c for _, c in found["-o"]} >= {"download", "plot", "paper"}
    assert {c for _, c in found["-O"]} == {"submit"}


def test_o_in_submit_explains_instead_of_guessing(capsys):
    from rayduff.cli import main

    with pytest.raises(SystemExit) as info:
        main(["submit", "lyapunov", "F=0:1:3", "-o", "periods=200"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "-o is --output" in err and "-O/--option" in err


def test_version(capsys):
    from importlib import metadata

    from rayduff.cli import main

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"rayduff {metadata.version('rayduff')}"


def test_bad_request_reaches_stderr(cli):
    code, out, err = cli("submit", "lyapunov", "F=0:1:3", "Omega=-1")
    assert code != 0 and out == ""
    assert "Omega" in err and "error" in err
    code, out, err = cli("submit", "lyapunov", "F=0:1:3", "-O", "no_such_option=3")
    assert code != 0 and "no_such_option" in err
    code, out, err = cli("status", "no-such-job")
    assert code != 0 and "404" in err
    code, out, err = cli("submit", "lyapunov", "F=0:1")
    assert code == 2 and "START:STOP:NUM" in err


def test_the_rayduff_entry_point(live_server):
    pytest.importorskip("rayduff.cli", reason="rayduff/cli.py not there")
    env = {**os.environ, "RAYDUFF_URL": live_server}
    r = subprocess.run([sys.executable, "-c", "import sys; from rayduff.cli import main; sys.exit(main())",
                        "submit", "lyapunov", "F=0:1:3", "Omega=-1"], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode != 0 and "Omega" in r.stderr
    r = subprocess.run([sys.executable, "-c", "import sys; from rayduff.cli import main; sys.exit(main())", "list"],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "rayduff.cli", "--version"], capture_output=True, text=True, env=env,
                       timeout=60)
    assert r.returncode == 0 and r.stdout.startswith("rayduff ") and "unknown" not in r.stdout, (r.stdout, r.stderr)
