"""moto's S3 server with its buckets made: the object storage of docker-compose.objectstore.yml.

    python3 serve.py [--host 127.0.0.1] [--port 9000] BUCKET...

A test double of object storage (moto keeps every object in memory: they are gone when it
stops), started by the stack so that it needs no cloud account. It listens on HOST:PORT, makes
each BUCKET (rayduff's service does not make its store root's bucket: a real one is made by
whoever owns the storage), prints ``ready`` and serves until SIGTERM or SIGINT.

DESIGN CHOICE: moto's ThreadedMotoServer (its documented in-process server) rather than its
``moto_server`` command: the buckets are made through the server's own S3 API before the
container reports healthy, and SIGTERM (``docker stop``, PID 1 of the container) ends it at
once instead of after Docker's 10 s.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

import boto3
from botocore.exceptions import ClientError
from moto.server import ThreadedMotoServer


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=9000, help="port (default 9000)")
    parser.add_argument("buckets", nargs="+", metavar="BUCKET", help="buckets to make at start")
    args = parser.parse_args(argv)

    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    server = ThreadedMotoServer(ip_address=args.host, port=args.port, verbose=False)
    server.start()
    # moto accepts any credentials; these only keep botocore from looking for real ones
    s3 = boto3.client("s3", endpoint_url=f"http://{args.host}:{args.port}", region_name="us-east-1",
                      aws_access_key_id="moto", aws_secret_access_key="moto")
    for bucket in args.buckets:
        try:
            s3.create_bucket(Bucket=bucket)
        except ClientError as exc:  # a name S3 refuses: say which, in one line
            print(f"serve.py: error: BUCKET {bucket!r}: {exc.response['Error']['Message']}", file=sys.stderr)
            server.stop()
            return 2
    print(f"ready: s3 on http://{args.host}:{args.port}, buckets {', '.join(args.buckets)}", flush=True)
    stop.wait()
    server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
