"""``rayduff worker SCHEDULER``: join a running service's dask cluster from any host.

It first compares this installation's code hash (the result cache's) with the one the service
published on its scheduler (:mod:`service.code_check`); where they differ it says so, naming
both, and exits 1 without taking a task. Where they agree it becomes dask's own worker
(``dask worker SCHEDULER``, the process replaced by it), so signals, the nanny, ``--lifetime``
and reconnection are dask's. The service's worker plugins (lower CPU priority, kernel warm-up:
:mod:`service.worker_plugins`) reach it from the scheduler, where the service registered them:
every worker that joins gets them, this one as the embedded ones.

DESIGN CHOICE: check, then exec ``dask worker``, rather than a ``distributed.Nanny`` run here:
dask's CLI is the tested way to run a worker (its signal handling and graceful close at
``--lifetime`` included), and the check cannot be skipped by a flag of ours. The check runs
once, before the worker connects: a service restarted later with other code publishes its new
hash, but a worker already running is not asked again (restart workers with the service).
"""

from __future__ import annotations

import os
import sys

HELP = "join a running service's dask cluster as a worker (after checking its code is the service's)"


def register(subparsers) -> None:
    p = subparsers.add_parser("worker", help=HELP, description=HELP)
    p.add_argument("scheduler", metavar="SCHEDULER",
                   help="the service's dask scheduler (tcp://HOST:8786: `rayduff serve --cluster ADDRESS`'s, "
                        "or the one its cluster started; /health names it)")
    p.add_argument("--nthreads", type=int, default=1, help="threads of the worker (default 1: the kernels are "
                   "single-threaded; run one worker per core)")
    p.add_argument("--lifetime", default=None, help="end gracefully after this long (55m, 1h), the tasks moved to "
                   "other workers: below a batch job's walltime (dask's --lifetime)")
    p.add_argument("--lifetime-stagger", default=None, help="random spread of --lifetime (5m; dask's --lifetime-stagger)")
    p.add_argument("--lifetime-restart", action="store_true", help="start again after --lifetime (dask's)")
    p.add_argument("--name", default=None, help="the worker's name (default: dask's)")
    p.add_argument("--host", default=None, help="the address the worker listens on (default: dask's choice)")
    p.add_argument("--no-nanny", action="store_true", help="no nanny process (dask's --no-nanny)")
    p.add_argument("--connect-timeout", default="30s", help="longest wait for the scheduler (default 30s)")
    p.set_defaults(func=run)


def run(args) -> int:
    # deferred: every command's module is imported to build the parser, and the client
    # commands must not load dask nor the server (tests/test_architecture.py)
    from dask.utils import parse_timedelta
    from distributed import Client

    from service.code_check import CodeMismatch, check

    for flag in ("lifetime", "lifetime_stagger", "connect_timeout"):
        value = getattr(args, flag)
        try:
            if value is not None:
                parse_timedelta(value)
        except (ValueError, KeyError, TypeError):
            print(f"rayduff worker: --{flag.replace('_', '-')}: must be a duration such as 55m, 1h or 30s, "
                  f"got {value!r}", file=sys.stderr)
            return 2
    if args.nthreads < 1:
        print(f"rayduff worker: --nthreads: must be >= 1, got {args.nthreads}", file=sys.stderr)
        return 2
    try:
        with Client(args.scheduler, timeout=args.connect_timeout, set_as_default=False) as client:
            ours = check(client, args.scheduler)
    except CodeMismatch as exc:
        print(f"rayduff worker: {exc}", file=sys.stderr)
        return 1
    except (OSError, TimeoutError, ValueError) as exc:
        print(f"rayduff worker: cannot reach the scheduler at {args.scheduler}: {str(exc).splitlines()[0]}",
              file=sys.stderr)
        return 2
    print(f"rayduff worker: code hash {ours} is the service's; joining {args.scheduler}", file=sys.stderr, flush=True)
    command = dask_worker_command(args)
    os.execv(command[0], command)
    return 0  # not reached: the process is dask's worker now


def dask_worker_command(args) -> list[str]:
    """The ``dask worker`` command line that ``args`` ask for."""
    command = [sys.executable, "-m", "distributed.cli.dask_worker", args.scheduler, "--nthreads", str(args.nthreads)]
    for flag in ("lifetime", "lifetime_stagger", "name", "host"):
        value = getattr(args, flag)
        if value is not None:
            command += [f"--{flag.replace('_', '-')}", str(value)]
    if args.lifetime_restart:
        command.append("--lifetime-restart")
    if args.no_nanny:
        command.append("--no-nanny")
    return command
