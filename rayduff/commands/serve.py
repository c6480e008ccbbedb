"""``rayduff serve``: the API with an embedded 2-process dask cluster, or pointed at one.

Every setting is a flag here and a ``RAYDUFF_*`` environment variable (flag wins); see
:class:`service.config.Settings`.
"""

from __future__ import annotations

import logging
import sys

HELP = "run the scan service (HTTP API + dask workers)"


def register(subparsers) -> None:
    from service.config import Settings

    p = subparsers.add_parser("serve", help=HELP, description=HELP)
    for name, info in Settings.describe().items():
        flag = "--" + name.replace("_", "-")
        default = info["default"]
        p.add_argument(flag, dest=name, type=info["type"], default=None,
                       help=f"{info['help']} (env {info['env']}; default {default})")
    p.set_defaults(func=run)


def run(args) -> int:
    import uvicorn

    from service.app import create_app
    from service.clusters import require
    from service.config import Settings

    overrides = {name: getattr(args, name) for name in Settings.describe()}
    try:
        settings = Settings.from_env(**overrides)
        require(settings)  # the chosen cluster's optional library (rayduff[hpc], rayduff[kubernetes])
    except (ValueError, RuntimeError) as exc:
        # one line, no traceback, exit status 2 (a usage error): a container whose setting is
        # wrong says why once and stops, instead of restarting into the same traceback
        print(f"rayduff serve: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    log = logging.getLogger("rayduff.service")
    loopback = settings.host in ("127.0.0.1", "localhost", "::1")
    if settings.token or settings.users_file:
        log.info("bearer-token authentication on: every request but /health needs 'Authorization: Bearer <token>'"
                 "%s", f" of a user of {settings.users_file}" if settings.users_file else "")
    elif loopback:
        log.info("no token set: binding loopback (%s) only; set --token or RAYDUFF_TOKEN before binding "
                 "another interface", settings.host)
    else:
        log.warning("binding %s without a token: the API is reachable from other machines and has no "
                    "authentication (set --token or RAYDUFF_TOKEN)", settings.host)
    app = create_app(settings)
    # DESIGN CHOICE: uvicorn's defaults (http="auto", loop="auto") serve with httptools and uvloop,
    # dependencies of this package for that reason: parsing and writing HTTP in C halves the
    # event loop's share of a status request (benchmarks/load.py, 2 cores: status p50 12-14 ms ->
    # 5-9 ms, p99 83-110 -> 67-96 ms with the cluster saturated). Without them it falls back to h11.
    # Behind a reverse proxy: X-Forwarded-Proto and -For believed from the trusted proxies only
    # (uvicorn's proxy headers), and the path prefix the proxy strips (/rayduff/jobs reaches us as
    # /jobs) given to the app as the ASGI root_path, so request.base_url, and with it every link
    # and Location header, carries it (DESIGN CHOICE: uvicorn's, the ASGI server's, as FastAPI
    # asks since its own root_path parameter was deprecated)
    server = uvicorn.Server(uvicorn.Config(app, host=settings.host, port=settings.port,
                                           log_level=settings.log_level.lower(), timeout_graceful_shutdown=10,
                                           proxy_headers=True, forwarded_allow_ips=settings.forwarded_allow_list,
                                           root_path=settings.root_path))
    stop = server.handle_exit

    def handle_exit(sig, frame) -> None:
        # requests waiting on a job (GET /jobs/{id}?wait=) answer now: uvicorn waits for open
        # requests before it stops, and would otherwise hold a stop up to the grace period
        app.state.rayduff.events.close()
        stop(sig, frame)

    server.handle_exit = handle_exit  # uvicorn installs this as its SIGINT/SIGTERM handler
    server.run()
    return 0
