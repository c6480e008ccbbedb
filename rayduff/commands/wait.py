"""``rayduff wait JOB``: wait for a job with a progress bar; exit 1 if it failed or was dismissed."""

from __future__ import annotations

from ._support import add_url_argument, client_from, command, format_info

HELP = "wait for job(s) to finish (progress bar on stderr); non-zero exit if one failed"


def register(subparsers) -> None:
    p = subparsers.add_parser("wait", help=HELP, description=HELP)
    p.add_argument("job", nargs="+", help="job id(s)")
    p.add_argument("--timeout", type=float, default=None, help="give up after this many seconds")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    add_url_argument(p)
    p.set_defaults(func=run)


@command
def run(args) -> int:
    with client_from(args) as client:
        for job_id in args.job:
            info = client.job(job_id).wait(progress=args.progress, timeout=args.timeout)
            print(format_info(info))
    return 0
