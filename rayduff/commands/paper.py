"""``rayduff paper -o DIR [--quick] [--serve]``: reproduce every figure of the paper through the service."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager

import httpx

from ..client import Client, default_url
from ..errors import RayduffError
from ._support import add_url_argument, command

HELP = "recompute the paper's figures (PNGs and index.md) through a rayduff server"


def register(subparsers) -> None:
    p = subparsers.add_parser("paper", help=HELP, description=HELP)
    p.add_argument("-o", "--output", "--out", dest="output", metavar="DIR", required=True,
                   help="folder to write: the PNGs, index.md and jobs.json (--out: the same, its earlier name)")
    p.add_argument("--quick", action="store_true", help="tiny grids and short windows (for tests)")
    p.add_argument("--only", nargs="*", default=None, metavar="FIG",
                   help="only these panels (fig07, fig03b) or figure numbers (7)")
    p.add_argument("--max-in-flight", type=int, default=4, help="jobs submitted at once (default 4)")
    p.add_argument("--serve", action="store_true",
                   help="start a private `rayduff serve` (temporary data folder, loopback) for the run instead of "
                        "using --url")
    p.add_argument("--workers", type=int, default=2, help="with --serve: dask worker processes (default 2)")
    add_url_argument(p)
    p.set_defaults(func=run)


@contextmanager
def private_server(workers: int):
    """``rayduff serve`` on a free loopback port with a temporary data folder; yields its URL."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory(prefix="rayduff-paper-") as data:
        log = open(os.path.join(data, "server.log"), "wb")
        proc = subprocess.Popen(
            [sys.executable, "-m", "rayduff.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
             "--data-dir", os.path.join(data, "data"), "--workers", str(workers), "--log-level", "warning"],
            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        url = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + 180
            while True:
                if proc.poll() is not None:
                    raise RayduffError(f"rayduff serve exited with {proc.returncode}: "
                                       + open(log.name, errors="replace").read()[-2000:])
                try:
                    if httpx.get(url + "/health", timeout=5).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.monotonic() > deadline:
                    raise RayduffError("rayduff serve did not answer within 180 s")
                time.sleep(0.3)
            yield url
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(30)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(10)
            log.close()


@command
def run(args) -> int:
    from rayduff.paper import run as run_paper

    t0 = time.monotonic()

    def go(url):
        with Client(url, token=None if args.serve else args.server_token, timeout=120) as client:
            client.health()  # fail early, with the reason, if no server answers
            return run_paper(client, args.output, quick=args.quick, only=args.only, max_in_flight=args.max_in_flight,
                             log=lambda m: print(m, file=sys.stderr, flush=True))

    if args.serve:
        with private_server(args.workers) as url:
            results = go(url)
    else:
        results = go(args.server_url or default_url())
    bad = [o for o in results if o.status != "successful" or o.error]
    print(f"{len(results) - len(bad)} of {len(results)} panels in {time.monotonic() - t0:.0f} s; "
          f"index: {os.path.join(args.output, 'index.md')}")
    for o in bad:
        print(f"  {o.panel.key}: {o.status} {o.error}", file=sys.stderr)
    return 1 if bad else 0
