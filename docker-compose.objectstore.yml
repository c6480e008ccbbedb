# rayduff with its job stores on object storage and its dask traffic in TLS: an S3 server (moto's,
# s3-server/), one scheduler, worker replicas and the API, each in containers of its own that share
# no volume. Every role reads and writes the job stores through the S3 API (--store-root s3://...),
# with the credentials and endpoint of its own environment (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY,
# AWS_ENDPOINT_URL, read by s3fs/botocore; none is in the image or in the tasks). The scheduler,
# the workers and the API's client speak tls:// only, with mutual certificates: a dask client
# without the cluster's certificate is refused. Standalone (not over docker-compose.yml: an override
# cannot take its shared volume away). Every container on the host's network, listening on 127.0.0.1
# only, as docker-compose.hostnet.yml (ports from the environment: RAYDUFF_SCHEDULER_PORT,
# RAYDUFF_SCHEDULER_HTTP_PORT, RAYDUFF_API_PORT, RAYDUFF_S3_PORT; defaults 8786, 8787, 8000, 9000).
#
#   rayduff certs certs            once: certs/tls-cert.pem and certs/tls-key.pem (rayduff/commands/certs.py)
#   export RAYDUFF_TLS_CERT="$(cat certs/tls-cert.pem)" RAYDUFF_TLS_KEY="$(cat certs/tls-key.pem)"
#   export RAYDUFF_TOKEN=... AWS_ACCESS_KEY_ID=... AWS_SECRET_ACCESS_KEY=...   (moto takes any keys)
#   docker-compose -p rayduff-s3 -f docker-compose.objectstore.yml up -d --build
#
# DESIGN CHOICE: the certificate and key reach the containers as the PEM text in dask's own
# configuration variables (DASK_DISTRIBUTED__COMM__TLS__CA_FILE, ...__<ROLE>__CERT, ...__KEY):
# distributed takes the text in place of a path, and `dask scheduler`, `dask worker` and the API's
# client all read that configuration (service/dask_tls.py), so no file is mounted. They are in the
# environment of the container (`docker inspect` shows them, as it shows RAYDUFF_TOKEN): keep the
# docker daemon to yourself. The dashboards stay plain HTTP on loopback (the health checks read them).
# The S3 server keeps its objects in memory: `docker-compose down` (or its restart) loses every job's
# result, while the API's ledger (its own volume) remembers the jobs. A real object store: point
# AWS_ENDPOINT_URL at it and leave the s3 service out.
# tests/test_objectstore_stack.py runs this stack; tests/test_objectstore_compose.py reads this file.

x-rayduff: &rayduff
  build:
    context: .
    network: host  # pip in the build reaches the package index through the host's network
    args:
      BASE_IMAGE: ${RAYDUFF_BASE_IMAGE:-python:3.11-slim}
  image: ${RAYDUFF_IMAGE:-rayduff:latest}
  network_mode: host
  restart: unless-stopped

# dask's TLS in every role: encryption required, the cluster's CA (each role adds its own pair)
x-tls: &tls
  DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION: "True"
  DASK_DISTRIBUTED__COMM__TLS__CA_FILE: ${RAYDUFF_TLS_CERT:?set RAYDUFF_TLS_CERT and RAYDUFF_TLS_KEY to the PEM text of `rayduff certs DIR`'s files}

# the object store, for the roles that read and write job stores (the API and the workers)
x-store: &store
  AWS_ACCESS_KEY_ID: ${AWS_ACCESS_KEY_ID:?set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, the object store's credentials}
  AWS_SECRET_ACCESS_KEY: ${AWS_SECRET_ACCESS_KEY:?set AWS_SECRET_ACCESS_KEY}
  AWS_ENDPOINT_URL: http://127.0.0.1:${RAYDUFF_S3_PORT:-9000}
  AWS_DEFAULT_REGION: us-east-1

services:
  s3:
    build:
      context: s3-server
      network: host
      args:
        BASE_IMAGE: ${RAYDUFF_BASE_IMAGE:-python:3.11-slim}
    image: ${RAYDUFF_S3_IMAGE:-rayduff-s3:latest}
    network_mode: host
    command: ["--host", "127.0.0.1", "--port", "${RAYDUFF_S3_PORT:-9000}", "${RAYDUFF_BUCKET:-rayduff}"]
    restart: unless-stopped
    healthcheck:  # healthy once its bucket is there (serve.py makes it after the server starts)
      test: ["CMD", "python3", "-c", "import urllib.request as u; u.urlopen(u.Request('http://127.0.0.1:${RAYDUFF_S3_PORT:-9000}/${RAYDUFF_BUCKET:-rayduff}', method='HEAD'), timeout=5)"]
      interval: 2s
      timeout: 6s
      retries: 10

  scheduler:
    <<: *rayduff
    command: ["dask", "scheduler", "--host", "tls://127.0.0.1", "--port", "${RAYDUFF_SCHEDULER_PORT:-8786}",
              "--dashboard-address", "127.0.0.1:${RAYDUFF_SCHEDULER_HTTP_PORT:-8787}"]
    environment:
      <<: *tls
      DASK_DISTRIBUTED__COMM__TLS__SCHEDULER__CERT: ${RAYDUFF_TLS_CERT}
      DASK_DISTRIBUTED__COMM__TLS__SCHEDULER__KEY: ${RAYDUFF_TLS_KEY:?set RAYDUFF_TLS_KEY}
    tmpfs: [/data]  # in place of the image's VOLUME /data (an anonymous volume): nothing is kept there
    healthcheck:
      test: ["CMD", "python3", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:${RAYDUFF_SCHEDULER_HTTP_PORT:-8787}/health', timeout=5)"]
      interval: 2s
      timeout: 6s
      retries: 5
      start_period: 10s

  # the workers: replicas of one service (each container is one dask worker process, one thread)
  worker:
    <<: *rayduff
    command: ["dask", "worker", "tls://127.0.0.1:${RAYDUFF_SCHEDULER_PORT:-8786}", "--nthreads", "1",
              "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"]
    environment:
      <<: [*tls, *store]
      DASK_DISTRIBUTED__COMM__TLS__WORKER__CERT: ${RAYDUFF_TLS_CERT}
      DASK_DISTRIBUTED__COMM__TLS__WORKER__KEY: ${RAYDUFF_TLS_KEY:?set RAYDUFF_TLS_KEY}
    tmpfs: [/data]
    deploy:
      replicas: ${RAYDUFF_WORKERS:-2}
    depends_on:
      scheduler:
        condition: service_healthy
      s3:
        condition: service_healthy
    healthcheck:
      # as docker-compose.hostnet.yml's: healthy when the scheduler lists a worker listening on a port
      # of this container and that worker's /health answers ok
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
      interval: 2s
      timeout: 6s
      retries: 5
      start_period: 20s

  api:
    <<: *rayduff
    command: ["rayduff", "serve", "--host", "127.0.0.1", "--port", "${RAYDUFF_API_PORT:-8000}",
              "--scheduler", "tls://127.0.0.1:${RAYDUFF_SCHEDULER_PORT:-8786}", "--data-dir", "/data",
              "--store-root", "s3://${RAYDUFF_BUCKET:-rayduff}/jobs"]
    environment:
      <<: [*tls, *store]
      DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT: ${RAYDUFF_TLS_CERT}
      DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY: ${RAYDUFF_TLS_KEY:?set RAYDUFF_TLS_KEY}
      RAYDUFF_TOKEN: ${RAYDUFF_TOKEN:?set RAYDUFF_TOKEN, the bearer token the API requires (at least 8 characters, no spaces)}
    # the ledger, the API's alone (the job stores are in the bucket)
    volumes:
      - rayduff-ledger:/data
    # not restarted by Docker, as in docker-compose.yml: a refused setting exits 2 with one line, once
    restart: "no"
    depends_on:
      scheduler:
        condition: service_healthy
      s3:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python3", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:${RAYDUFF_API_PORT:-8000}/health', timeout=5)"]
      interval: 2s
      timeout: 6s
      retries: 5
      start_period: 30s

volumes:
  rayduff-ledger:
