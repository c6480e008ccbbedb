"""``rayduff list [--status S] [--kind K]``: the server's jobs, one line each."""

from __future__ import annotations

import json

from worker.status import STATUSES

from ._support import add_url_argument, client_from, command, format_info

HELP = "list jobs (id, kind, status, progress, message)"


def register(subparsers) -> None:
    p = subparsers.add_parser("list", help=HELP, description=HELP)
    p.add_argument("--status", choices=STATUSES)
    p.add_argument("--kind", help="only jobs of this kind")
    p.add_argument("--limit", type=int, default=None, help="at most this many")
    p.add_argument("--json", action="store_true", help="print the statusInfo list as JSON")
    add_url_argument(p)
    p.set_defaults(func=run)


@command
def run(args) -> int:
    with client_from(args) as client:
        jobs = client.jobs(status=args.status, kind=args.kind, limit=args.limit)
    if args.json:
        print(json.dumps(jobs, indent=2))
    else:
        for info in jobs:
            print(format_info(info))
    return 0
