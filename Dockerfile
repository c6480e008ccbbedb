# One image for every role of the compose topology: dask scheduler, dask workers, the API.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    NUMBA_CACHE_DIR=/var/cache/rayduff/numba \
    RAYDUFF_DATA_DIR=/data

WORKDIR /opt/rayduff
COPY pyproject.toml README.md ./
COPY rayduff_kernels ./rayduff_kernels
COPY worker ./worker
COPY service ./service
RUN pip install . \
 && useradd --create-home --uid 1000 rayduff \
 && mkdir -p /data "$NUMBA_CACHE_DIR" \
 && chown -R rayduff /data "$NUMBA_CACHE_DIR"

USER rayduff
# compile the kernels once into numba's on-disk cache, so no container compiles per chunk
RUN python -c "from worker.tasks import warm_kernels; warm_kernels()"

VOLUME ["/data"]
EXPOSE 8000 8786
CMD ["rayduff", "serve", "--host", "0.0.0.0", "--port", "8000", "--data-dir", "/data"]
