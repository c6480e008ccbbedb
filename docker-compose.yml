# rayduff on a dask cluster: one scheduler, two workers and the API, all from one image,
# sharing one volume mounted at /data in every container (ledger and result stores).
#   docker compose up --build        then   curl http://localhost:8000/health
# tests/test_service_compose.py runs these same commands as local processes on loopback.
name: rayduff

x-rayduff: &rayduff
  build: .
  image: rayduff:latest
  volumes:
    - rayduff-data:/data
  restart: unless-stopped

services:
  scheduler:
    <<: *rayduff
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--dashboard-address", ":8787"]
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8787/health', timeout=5)"]
      interval: 10s
      timeout: 6s
      retries: 5
      start_period: 10s

  worker-1:
    <<: *rayduff
    command: ["dask", "worker", "tcp://scheduler:8786", "--nthreads", "1", "--name", "worker-1", "--dashboard-address", ":8788"]
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck: &worker-health
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8788/health', timeout=5)"]
      interval: 10s
      timeout: 6s
      retries: 5
      start_period: 20s

  worker-2:
    <<: *rayduff
    command: ["dask", "worker", "tcp://scheduler:8786", "--nthreads", "1", "--name", "worker-2", "--dashboard-address", ":8788"]
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck: *worker-health

  api:
    <<: *rayduff
    command: ["rayduff", "serve", "--host", "0.0.0.0", "--port", "8000", "--scheduler", "tcp://scheduler:8786", "--data-dir", "/data"]
    ports:
      - "8000:8000"
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=5)"]
      interval: 10s
      timeout: 6s
      retries: 5
      start_period: 30s

volumes:
  rayduff-data:
