"""``rayduff cancel JOB... [--yes]``: dismiss jobs, which deletes their results (asks first)."""

from __future__ import annotations

import sys

from ._support import add_url_argument, client_from, command, format_info

HELP = "dismiss job(s): stop them and DELETE their results on the server (asks first; --yes does not)"


def register(subparsers) -> None:
    p = subparsers.add_parser("cancel", help=HELP, description=HELP)
    p.add_argument("job", nargs="+", help="job id(s)")
    p.add_argument("-y", "--yes", action="store_true",
                   help="do not ask: dismiss and delete the results (needed when stdin is not a terminal)")
    add_url_argument(p)
    p.set_defaults(func=run)


def warning(jobs: list[str]) -> str:
    which = f"job {jobs[0]}" if len(jobs) == 1 else f"{len(jobs)} jobs ({', '.join(jobs)})"
    return (f"cancelling {which} dismisses it: its computation stops and its results on the server (the "
            f"stored data, NetCDF and plot) are deleted; this cannot be undone")


@command
def run(args) -> int:
    if not args.yes:
        # DESIGN CHOICE: never a silent deletion; where nobody can answer (a script, a pipe),
        # refuse and say how to confirm instead of guessing either way
        if not sys.stdin or not sys.stdin.isatty():
            print(f"rayduff: error: {warning(args.job)}. stdin is not a terminal, so nobody can confirm: run "
                  f"`rayduff cancel --yes {' '.join(args.job)}` to go ahead", file=sys.stderr)
            return 2
        sys.stderr.write(f"{warning(args.job)}.\nDismiss and delete? [y/N] ")
        sys.stderr.flush()
        answer = sys.stdin.readline().strip().lower()
        if answer not in ("y", "yes"):
            print("rayduff: nothing dismissed", file=sys.stderr)
            return 1
    with client_from(args) as client:
        for job_id in args.job:
            print(format_info(client.job(job_id).cancel()))
    return 0
