# rayduff on a dask cluster: one scheduler, worker replicas and the API, all from one image,
# sharing one volume mounted at /data in every container (ledger and result stores).
# README.md's "In containers" says how to run it (tests/test_readme_container.py runs that as written):
#   (umask 077 && echo "RAYDUFF_TOKEN=$RAYDUFF_TOKEN" > .env)      once: docker-compose reads .env for
#   docker-compose up -d --build                                    every command (ps, logs, down too)
#   curl http://127.0.0.1:8000/health
# The API needs a bearer token (RAYDUFF_TOKEN: at least 8 characters, no spaces) for everything but
# /health: compose refuses the stack without one, and the API refuses one that breaks the rule (it
# exits with status 2 and one line in `docker-compose logs api`). It is published on the host's
# loopback only, port RAYDUFF_API_PORT (default 8000): RAYDUFF_PUBLISH=0.0.0.0 publishes it on every
# interface. More workers: RAYDUFF_WORKERS=4 (or `docker-compose up --scale worker=4`).
# Without an image registry, build on a base made from Debian's packages (.ci/base-image):
#   RAYDUFF_BASE_IMAGE=rayduff-base:bookworm ...
# tests/test_service_compose.py runs these same commands as local processes on loopback;
# tests/test_container.py runs the stack itself, with docker-compose.hostnet.yml over this file.

x-rayduff: &rayduff
  build:
    context: .
    network: host  # pip in the build reaches the package index through the host's network
    args:
      BASE_IMAGE: ${RAYDUFF_BASE_IMAGE:-python:3.11-slim}
  image: ${RAYDUFF_IMAGE:-rayduff:latest}
  volumes:
    - rayduff-data:/data
  restart: unless-stopped

services:
  scheduler:
    <<: *rayduff
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--dashboard-address", ":8787"]
    healthcheck:
      test: ["CMD", "python3", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8787/health', timeout=5)"]
      interval: 10s
      timeout: 6s
      retries: 5
      start_period: 10s

  # the workers: replicas of one service (each container is one dask worker process, one thread)
  worker:
    <<: *rayduff
    command: ["dask", "worker", "tcp://scheduler:8786", "--nthreads", "1", "--dashboard-address", ":8788"]
    deploy:
      replicas: ${RAYDUFF_WORKERS:-2}
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python3", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8788/health', timeout=5)"]
      interval: 10s
      timeout: 6s
      retries: 5
      start_period: 20s

  api:
    <<: *rayduff
    command: ["rayduff", "serve", "--host", "0.0.0.0", "--port", "8000", "--scheduler", "tcp://scheduler:8786", "--data-dir", "/data"]
    environment:
      RAYDUFF_TOKEN: ${RAYDUFF_TOKEN:?set RAYDUFF_TOKEN (in .env or the environment), the bearer token the API requires (at least 8 characters, no spaces)}
    ports:
      - "${RAYDUFF_PUBLISH:-127.0.0.1}:${RAYDUFF_API_PORT:-8000}:8000"
    # DESIGN CHOICE: not restarted by Docker. A setting the API refuses (a token too short) makes
    # `rayduff serve` exit with status 2 and one line; restarted, it would say so again every few
    # seconds for ever, and no restart policy tells that exit from a crash. So the API stops:
    # `docker-compose ps` shows it exited (Exit 2), `docker-compose logs api` says why. The cost:
    # after a crash or a reboot too, `docker-compose up -d` starts it again. The scheduler and the
    # workers keep `unless-stopped`.
    restart: "no"
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python3", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=5)"]
      interval: 10s
      timeout: 6s
      retries: 5
      start_period: 30s

volumes:
  rayduff-data:
