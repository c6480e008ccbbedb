"""``rayduff status JOB``: the job's status, progress and message (or its statusInfo as JSON)."""

from __future__ import annotations

import json

from ._support import add_url_argument, client_from, command, format_info

HELP = "show a job's status and progress"


def register(subparsers) -> None:
    p = subparsers.add_parser("status", help=HELP, description=HELP)
    p.add_argument("job", nargs="+", help="job id(s)")
    p.add_argument("--json", action="store_true", help="print the statusInfo as JSON")
    add_url_argument(p)
    p.set_defaults(func=run)


@command
def run(args) -> int:
    with client_from(args) as client:
        infos = [client.job(j).status() for j in args.job]
    if args.json:
        print(json.dumps(infos[0] if len(infos) == 1 else infos, indent=2))
    else:
        for info in infos:
            print(format_info(info))
    return 0
