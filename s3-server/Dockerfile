# The object storage of docker-compose.objectstore.yml: moto's S3 server (serve.py), a test double
# that keeps every object in memory. A separate image, not a stage of ../Dockerfile: it is a
# test tool (moto is in rayduff's test extra only), and Docker's legacy builder, which
# docker-compose 1.29 uses, builds every stage before the target, so a stage there would add
# moto's build to every build of the service's image.
#
#   docker build --network host --build-arg BASE_IMAGE=rayduff-base:bookworm -t rayduff-s3:latest s3-server
#
# BASE_IMAGE: as ../Dockerfile's (python3 >= 3.11, its venv module, a CA bundle for pip).
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}

# a virtual environment, as ../Dockerfile's (Debian's python3 refuses pip outside one, PEP 668)
ENV PYTHONUNBUFFERED=1 PATH=/opt/venv/bin:$PATH

# moto[server]: the standalone server's dependencies (flask among them), as moto documents it;
# the version the tests ran against on the host (tests/test_storage_s3.py). pip trusts the base
# image's CA bundle (.ci/base-image puts this machine's there).
RUN python3 -m venv /opt/venv \
 && pip install --no-cache-dir --cert /etc/ssl/certs/ca-certificates.crt "moto[server]==5.2.1" \
 && pip check \
 && useradd --create-home --uid 1000 moto

COPY serve.py /opt/s3-server/serve.py
USER moto
ENTRYPOINT ["python3", "/opt/s3-server/serve.py"]
CMD ["--host", "127.0.0.1", "--port", "9000", "rayduff"]
