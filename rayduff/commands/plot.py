"""``rayduff plot JOB [-o FILE.png] [--overlay JOB2] [--local]``: the job's plot as PNG (the server's, or drawn here)."""

from __future__ import annotations

from ._support import add_url_argument, client_from, command

HELP = "save a job's plot as PNG"


def register(subparsers) -> None:
    p = subparsers.add_parser("plot", help=HELP, description=HELP)
    p.add_argument("job", help="job id")
    p.add_argument("-o", "--output", metavar="FILE", help="file to write (default: JOB.png)")
    p.add_argument("--overlay", metavar="JOB2",
                   help="a job drawn over the plot: a continuation's branches over an amplitude or bifurcation plot, "
                        "a bifurcation_curve's curves over a 2-D lyapunov map")
    p.add_argument("--local", action="store_true",
                   help="render here from the dataset (over HTTP) instead of fetching the server's PNG")
    add_url_argument(p)
    p.set_defaults(func=run)


@command
def run(args) -> int:
    out = args.output or f"{args.job}.png"
    with client_from(args) as client:
        job = client.job(args.job)
        if args.local:
            from worker.figures import render  # the kinds' own plots (loads the kernels)

            over = client.job(args.overlay).dataset() if args.overlay else None
            with open(out, "wb") as fh:
                fh.write(render(job.dataset(), overlay=over))
        else:
            job.plot(out, overlay=args.overlay)
    print(out)
    return 0
