# One image for every role of the compose topology: dask scheduler, dask workers, the API.
#
#   docker build --network host -t rayduff:latest .
#   docker build --network host --build-arg BASE_IMAGE=rayduff-base:bookworm -t rayduff:latest .
#
# BASE_IMAGE: any image with python3 (>= 3.11), its venv module and a CA bundle at
# /etc/ssl/certs/ca-certificates.crt. Where no image registry is reachable, .ci/base-image makes
# one from Debian's packages (and this machine's CA bundle, which pip here must trust).
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}

# DESIGN CHOICE: a virtual environment, not the base's system Python: Debian's python3 refuses
# `pip install` outside one (PEP 668), and python:3.11-slim works the same way with it.
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_CERT=/etc/ssl/certs/ca-certificates.crt \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH \
    NUMBA_CACHE_DIR=/var/cache/rayduff/numba \
    RAYDUFF_DATA_DIR=/data

WORKDIR /opt/rayduff
RUN python3 -m venv /opt/venv \
 && useradd --create-home --uid 1000 rayduff \
 && mkdir -p /data "$NUMBA_CACHE_DIR" \
 && chown rayduff /data "$NUMBA_CACHE_DIR"

# DESIGN CHOICE: the dependencies in a layer of their own, made from pyproject.toml alone (its
# [build-system] requires, [project] dependencies and those of the extras in RAYDUFF_EXTRAS, read
# with tomllib), before any source is copied: an edit of the sources rebuilds only the layers
# below, in seconds, without the network.
# DESIGN CHOICE: the s3 extra (s3fs) is in the image by default: containers on several hosts share
# no folder, so their job stores go to object storage (--store-root s3://...,
# docker-compose.objectstore.yml); RAYDUFF_EXTRAS="" builds without it, "s3,hpc" adds another.
ARG RAYDUFF_EXTRAS=s3
COPY pyproject.toml ./
RUN python3 -c 'import os, tomllib; p = tomllib.load(open("pyproject.toml", "rb")); \
extras = [e.strip() for e in os.environ["RAYDUFF_EXTRAS"].split(",") if e.strip()]; \
unknown = sorted(set(extras) - set(p["project"]["optional-dependencies"])); \
assert not unknown, f"RAYDUFF_EXTRAS: no such extra in pyproject.toml: {unknown}"; \
print("\n".join(p["build-system"]["requires"] + p["project"]["dependencies"] \
                + [r for e in extras for r in p["project"]["optional-dependencies"][e]]))' > /tmp/requirements.txt \
 && pip install -r /tmp/requirements.txt \
 && rm /tmp/requirements.txt

COPY README.md ./
COPY rayduff_kernels ./rayduff_kernels
COPY worker ./worker
COPY service ./service
COPY rayduff ./rayduff
# --no-deps: every dependency is in the layer above; `pip check` fails the build if one is missing
RUN pip install --no-deps --no-build-isolation . \
 && pip check \
 && rm -rf build ./*.egg-info

USER rayduff
# The service imports (a missing runtime dependency fails the build here, not at start-up), and the
# kernels compile once into numba's on-disk cache, so no container compiles them per chunk.
# DESIGN CHOICE: run from /, not from the source folder: numba's cache is keyed by the source
# file's path, and the containers' processes import the installed copy in site-packages; warmed
# from /opt/rayduff (on sys.path as the working directory) the cache missed, and every worker
# compiled for 2.5 min at start-up before the API answered (the container test's 120 s ran out).
RUN cd / && python3 -c "import service.app; from worker.tasks import warm_kernels; warm_kernels()"

VOLUME ["/data"]
EXPOSE 8000 8786
# The API binds every interface of its container, so it refuses to start without a bearer token.
CMD ["sh", "-c", "if [ -z \"$RAYDUFF_TOKEN\" ]; then echo 'set RAYDUFF_TOKEN (the bearer token the API requires; at least 8 characters)' >&2; exit 2; fi; exec rayduff serve --host 0.0.0.0 --port 8000 --data-dir /data"]
