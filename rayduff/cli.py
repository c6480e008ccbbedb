"""``rayduff``: the command line. Sub-commands are the modules of :mod:`rayduff.commands`,
each with ``register(subparsers)`` adding its parser (and ``set_defaults(func=...)``).

A flag means the same in every sub-command (tests/test_cli_live.py checks it):

* ``-o/--output PATH``: the file (``download``, ``plot``) or folder (``paper``) the command writes;
* ``-O/--option NAME=VALUE``: a numerical option of a scan (``submit``; repeatable);
* ``--url``, ``--token``: the server and its bearer token (``serve --token`` sets the token it
  requires, the other commands send it);
* ``--json``: print JSON instead of one line per job; ``-y/--yes``: do not ask for confirmation.

``rayduff --version`` prints the installed package's version.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from pathlib import Path

from .version import version

__all__ = ["main", "build_parser", "version"]


def _command_modules():
    from . import commands

    folder = Path(commands.__file__).resolve().parent
    for info in sorted(pkgutil.iter_modules([str(folder)]), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        yield importlib.import_module(f"rayduff.commands.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rayduff", description="Distributed parameter scans of the modified "
                                     "Rayleigh-Duffing oscillator: the service and its client. -o/--output is "
                                     "always the file or folder a command writes, -O/--option a scan option.")
    parser.add_argument("--version", action="version", version=f"rayduff {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _command_modules():
        register = getattr(module, "register", None)
        if callable(register):
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    return int(func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
