"""``rayduff``: the command line. Sub-commands are the modules of :mod:`service.commands`,
each with ``register(subparsers)`` adding its parser (and ``set_defaults(func=...)``)."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from pathlib import Path

__all__ = ["main", "build_parser"]


def _command_modules():
    import service

    folder = Path(service.__file__).resolve().parent / "commands"
    for info in sorted(pkgutil.iter_modules([str(folder)]), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        yield importlib.import_module(f"service.commands.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rayduff", description="Distributed parameter scans of the modified "
                                     "Rayleigh-Duffing oscillator: the service and its client.")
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
