# Over docker-compose.yml: every container on the host's network, listening on 127.0.0.1 only, so
# all traffic stays on loopback (tests/test_container.py runs the stack this way). Same programs and
# flags as docker-compose.yml with its addresses changed: the ports come from the environment
# (defaults 8786, 8787 and 8000), the workers bind no fixed port (dask picks free ones, so replicas
# never collide) and reach the scheduler at 127.0.0.1.
# docker-compose 1.29 (Debian's) refuses a published port under host networking, and an override
# can only add ports: run the merged configuration without the API's `ports` (the token from .env,
# as README.md's "In containers" writes it, or from the environment; `config` writes it into hostnet.yml,
# so keep that file to yourself too):
#   docker-compose -f docker-compose.yml -f docker-compose.hostnet.yml config | python3 -c 'import sys, yaml;
#     d = yaml.safe_load(sys.stdin); d["services"]["api"].pop("ports"); yaml.safe_dump(d, sys.stdout)' > hostnet.yml
#   docker-compose -p rayduff -f hostnet.yml up -d
# tests/test_readme_container.py runs README.md's commands on such a file (COMPOSE_FILE), its token
# left as docker-compose.yml's ${RAYDUFF_TOKEN:?...}, so that the README's .env supplies it.

services:
  scheduler:
    network_mode: host
    command: ["dask", "scheduler", "--host", "127.0.0.1", "--port", "${RAYDUFF_SCHEDULER_PORT:-8786}",
              "--dashboard-address", "127.0.0.1:${RAYDUFF_SCHEDULER_HTTP_PORT:-8787}"]
    healthcheck:
      test: ["CMD", "python3", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:${RAYDUFF_SCHEDULER_HTTP_PORT:-8787}/health', timeout=5)"]
      interval: 2s

  worker:
    network_mode: host
    command: ["dask", "worker", "tcp://127.0.0.1:${RAYDUFF_SCHEDULER_PORT:-8786}", "--nthreads", "1",
              "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"]
    healthcheck:
      # its HTTP port is picked at start-up: healthy when the scheduler lists a worker listening on a
      # port of this container and that worker's /health answers ok
      test:
        - CMD
        - python3
        - -c
        - |
          import json, psutil, urllib.request as u
          url = "http://127.0.0.1:${RAYDUFF_SCHEDULER_HTTP_PORT:-8787}/json/identity.json"
          workers = json.load(u.urlopen(url, timeout=3))["workers"]
          mine = {c.laddr.port for c in psutil.net_connections("tcp") if c.status == "LISTEN" and c.pid}
          http = [w["services"]["dashboard"] for a, w in workers.items() if int(a.rsplit(":", 1)[1]) in mine]
          ok = http and all(u.urlopen(f"http://127.0.0.1:{p}/health", timeout=3).read() == b"ok" for p in http)
          raise SystemExit(0 if ok else 1)

  api:
    network_mode: host
    command: ["rayduff", "serve", "--host", "127.0.0.1", "--port", "${RAYDUFF_API_PORT:-8000}",
              "--scheduler", "tcp://127.0.0.1:${RAYDUFF_SCHEDULER_PORT:-8786}", "--data-dir", "/data"]
    healthcheck:
      test: ["CMD", "python3", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:${RAYDUFF_API_PORT:-8000}/health', timeout=5)"]
      interval: 2s
