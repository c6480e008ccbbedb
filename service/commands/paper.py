"""``rayduff paper --out DIR [--quick]``: reproduce every figure of the paper through the service."""

from __future__ import annotations

import sys
import time

from service.client import add_url_argument, client_from, command

HELP = "recompute the paper's figures (PNGs and index.md) through a running rayduff server"


def register(subparsers) -> None:
    p = subparsers.add_parser("paper", help=HELP, description=HELP)
    p.add_argument("--out", required=True, help="folder for the PNGs, index.md and jobs.json")
    p.add_argument("--quick", action="store_true", help="tiny grids and short windows (for tests)")
    p.add_argument("--only", nargs="*", default=None, metavar="FIG",
                   help="only these panels (fig07, fig03b) or figure numbers (7)")
    p.add_argument("--max-in-flight", type=int, default=4, help="jobs submitted at once (default 4)")
    add_url_argument(p)
    p.set_defaults(func=run)


@command
def run(args) -> int:
    from service.paper import run as run_paper

    t0 = time.monotonic()
    with client_from(args) as client:
        client.health()  # fail early, with the reason, if no server answers
        results = run_paper(client, args.out, quick=args.quick, only=args.only, max_in_flight=args.max_in_flight,
                            log=lambda m: print(m, file=sys.stderr, flush=True))
    bad = [o for o in results if o.status != "successful" or o.error]
    print(f"{len(results) - len(bad)} of {len(results)} panels in {time.monotonic() - t0:.0f} s; index: {args.out}/index.md")
    return 1 if bad else 0
