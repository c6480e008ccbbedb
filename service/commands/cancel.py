"""``rayduff cancel JOB``: dismiss a job (pending chunks cancelled, its store removed)."""

from __future__ import annotations

from service.client import add_url_argument, client_from, command, format_info

HELP = "dismiss job(s)"


def register(subparsers) -> None:
    p = subparsers.add_parser("cancel", help=HELP, description=HELP)
    p.add_argument("job", nargs="+", help="job id(s)")
    add_url_argument(p)
    p.set_defaults(func=run)


@command
def run(args) -> int:
    with client_from(args) as client:
        for job_id in args.job:
            print(format_info(client.job(job_id).cancel()))
    return 0
