"""What the sub-commands share: the server flags, the client they make, error reporting, one-line statuses."""

from __future__ import annotations

import functools
import math
import sys
from typing import Any, Callable, Mapping

from ..client import DEFAULT_URL, Client, default_url
from ..errors import JobFailed, ProblemError, RayduffError

__all__ = ["add_url_argument", "client_from", "command", "format_info"]


def add_url_argument(parser) -> None:
    """``--url`` of every sub-command that talks to a server."""
    parser.add_argument(
        "--url", dest="server_url", default=None, metavar="URL",
        help=f"the rayduff server (default: $RAYDUFF_URL or {DEFAULT_URL})",
    )
    parser.add_argument(
        "--token", dest="server_token", default=None, metavar="TOKEN",
        help="bearer token of a server started with --token (default: $RAYDUFF_TOKEN)",
    )


def client_from(args) -> Client:
    return Client(getattr(args, "server_url", None) or default_url(), token=getattr(args, "server_token", None))


def command(fn: Callable[[Any], int | None]) -> Callable[[Any], int]:
    """Run a sub-command: errors go to stderr, with the server's problem detail, and a non-zero
    exit status (1 for server and job errors, 2 for bad command-line input)."""

    @functools.wraps(fn)
    def run(args) -> int:
        try:
            return int(fn(args) or 0)
        except ProblemError as exc:
            print(f"rayduff: error: {exc}", file=sys.stderr)
            return 1
        except JobFailed as exc:
            print(f"rayduff: {exc}", file=sys.stderr)
            return 1
        except (RayduffError, TimeoutError) as exc:
            print(f"rayduff: error: {exc}", file=sys.stderr)
            return 1
        except ValueError as exc:
            print(f"rayduff: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("rayduff: interrupted", file=sys.stderr)
            return 130

    return run


def format_info(info: Mapping[str, Any]) -> str:
    """One line for a statusInfo: id, kind, status, progress, message."""
    pct = info.get("progress")
    pct_s = f"{float(pct):5.1f}%" if isinstance(pct, (int, float)) and not math.isnan(float(pct)) else "     -"
    msg = info.get("message") or ""
    return f"{info.get('jobID', '?'):<36} {str(info.get('processID', '')):<12} {str(info.get('status', '')):<11} {pct_s}  {msg}".rstrip()
