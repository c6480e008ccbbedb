"""``rayduff download JOB [-o FILE.nc]``: the job's result as NetCDF."""

from __future__ import annotations

import sys

from ._support import add_url_argument, client_from, command

HELP = "download a job's result as NetCDF"


def register(subparsers) -> None:
    p = subparsers.add_parser("download", help=HELP, description=HELP)
    p.add_argument("job", help="job id")
    p.add_argument("-o", "--output", metavar="FILE", help="file to write (default: JOB.nc)")
    add_url_argument(p)
    p.set_defaults(func=run)


@command
def run(args) -> int:
    out = args.output or f"{args.job}.nc"
    with client_from(args) as client:
        client.job(args.job).download(out)
    print(out)
    sys.stdout.flush()
    return 0
