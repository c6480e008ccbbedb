"""``rayduff submit KIND [NAME=VALUE | AXIS=START:STOP:NUM | AXIS=V1,V2,...] ... [-O OPTION=VALUE] [-I INPUT=JSON]``."""

from __future__ import annotations

import argparse
import json
import sys

from ..parsing import parse_assignments, parse_axis, parse_value
from ._support import add_url_argument, client_from, command

HELP = "submit a scan; prints its job id (axes as F=0:30:600 or F=5,10,15, parameters as name=value)"


def register(subparsers) -> None:
    p = subparsers.add_parser("submit", help=HELP, description=HELP)
    p.add_argument("kind", help="bifurcation, lyapunov, basin, amplitude or trajectory")
    p.add_argument("assignments", nargs="*", metavar="NAME=VALUE",
                   help="a fixed parameter (Omega=1/3) or an axis (F=0:30:600, F=5,10,15)")
    p.add_argument("-O", "--option", action="append", default=[], metavar="OPTION=VALUE",
                   help="a numerical option of the kind (repeatable), e.g. -O periods=200")
    p.add_argument("-I", "--input", action="append", default=[], metavar="INPUT=JSON",
                   help="an input of the kind's own, as JSON (repeatable), e.g. for continuation -I parameter='\"F\"' "
                        "-I range=[0,2] -I seeds='[{\"from\": \"state\", \"x\": 1, \"v\": 0}]'")
    p.add_argument("-o", "--output", action=NoOutput, nargs="?", help=argparse.SUPPRESS)
    p.add_argument("--wait", action="store_true", help="wait for the job to finish (progress bar on stderr)")
    p.add_argument("--plot", metavar="FILE", help="with --wait: save the plot PNG to FILE")
    p.add_argument("--json", action="store_true", help="print the statusInfo as JSON instead of the id")
    add_url_argument(p)
    p.set_defaults(func=run)


class NoOutput(argparse.Action):
    """``-o`` is ``--output`` in every command; submit writes no file, so it explains instead
    of taking ``-o periods=200`` (the option flag of earlier versions) as something else."""

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(f"{option_string} is --output (a file to write) in every rayduff command, and submit writes "
                     f"none: give options with -O/--option NAME=VALUE (e.g. -O periods=200), a plot file with "
                     f"--wait --plot FILE")


def split_assignments(items):
    """Axes (values with ':' or ',') and fixed parameters from NAME=VALUE tokens."""
    params, axes = {}, {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"{item!r}: expected NAME=VALUE or NAME=START:STOP:NUM")
        if ":" in value or "," in value:
            axis, spec = parse_axis(item)
            axes[axis] = spec
        else:
            params[name.strip()] = parse_value(value)
    return params, axes


def json_inputs(items) -> dict:
    """The kind's own inputs from INPUT=JSON tokens."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"{item!r}: expected INPUT=JSON")
        try:
            out[name.strip()] = json.loads(value)
        except ValueError as exc:
            raise ValueError(f"--input {name.strip()}: not JSON ({exc})") from None
    return out


@command
def run(args) -> int:
    params, axes = split_assignments(args.assignments)
    options = parse_assignments(args.option, "option")
    own = json_inputs(args.input)
    with client_from(args) as client:
        job = client.submit(args.kind, params=params, axes=axes, options=options, inputs=own)
        info = job.info
        if args.wait:
            info = job.wait(progress=True)
            if args.plot:
                job.plot(args.plot)
        print(json.dumps(info, indent=2) if args.json else job.id)
        sys.stdout.flush()
    return 0
