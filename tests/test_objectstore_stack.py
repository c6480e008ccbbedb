"""Issue 24, must show 1, and issue 23, must show 6: docker-compose.objectstore.yml run. An S3
server (moto's), a scheduler, two worker replicas and the API, each in a container of its own on
the host's network, the dask roles speaking TLS with the pair ``rayduff certs`` wrote, the object
store's credentials and endpoint in each container's environment.

* No shared volume: ``docker inspect`` of every container shows no volume or bind mount but the
  API's own ledger volume (the scheduler's and workers' /data is a tmpfs), and every socket of the
  stack listens on loopback.
* TLS: a dask client without the certificates (plain tcp://, tls:// with none, with another CA's,
  a TLS client trusting the CA but presenting no certificate) is refused by the scheduler; with
  them it connects, and every worker's address is tls://.
* A basin job (144 initial conditions, 14 tasks) whose dataset is identical, variable by variable,
  to the same request run by ``rayduff serve`` with its embedded cluster, although one worker
  container was killed (``docker kill``) while it held tasks of the job: those tasks were
  computed again by the other worker, and the result is in the bucket.

Needs what tests/containers.py names; where one is missing the test skips, except in CI.
"""

from __future__ import annotations

import json
import os
import secrets
import subprocess
import sys
import time
import warnings

import httpx
import numpy as np
import pytest
import s3fs
import xarray as xr
import yaml

from conftest import REPO, free_port, run_job
from containers import listening, require_docker, run, wait_for_workers
from service.executor import task_key
from tls_checks import assert_refuses_strangers, tls_client
from worker.store import JobStore

# Time budget. Measured here (2 cores shared with other engineers' tests): 187 s in all at load
# 15-18 with the images' layers cached (the embedded cluster's job 42 s with its server's start, the
# stack up with its workers' kernels loaded 27 s, the job with the kill 60 s, down 13 s); 270 s at
# load 6-8 with both images' source layers rebuilt (the build 179 s: moto[server] from PyPI, the
# service's sources and its kernels warmed in the build; embedded 27 s, up 19 s, job 37 s).
BUDGET_S = 600
pytestmark = [pytest.mark.timeout(BUDGET_S), pytest.mark.container]

STACK_FILE = REPO / "docker-compose.objectstore.yml"
BUCKET = "rayduff-stack"
#: the double well at F = 0.2 of tests/test_job_attractors.py: a fractal boundary, so twins differ
WELLS = {"eps": 1.0, "mu": 0.25, "beta": 0.0, "k1": 0.0, "k2": 0.0, "gamma": -1.0, "alpha": 0.0, "lambda": 1.0,
         "Omega": 1.2, "F": 0.2}
BASIN = {"params": WELLS, "axes": {"x0": {"start": -1.5, "stop": 1.5, "num": 12},
                                   "v0": {"start": -0.8, "stop": 0.8, "num": 12}},
         "options": {"chunk_points": 12}}
AWS = {"AWS_ACCESS_KEY_ID": "stack-test", "AWS_SECRET_ACCESS_KEY": "stack-test-" + secrets.token_hex(4)}


def open_zarr(url: str, job_id: str, headers: dict | None = None) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return xr.open_zarr(f"{url}/jobs/{job_id}/zarr", storage_options={"headers": headers or {}},
                            mask_and_scale=False).load()


def mounts(container_id: str) -> list[dict]:
    return json.loads(subprocess.run(["docker", "inspect", "-f", "{{json .Mounts}}", container_id],
                                     capture_output=True, text=True, check=True).stdout)


def test_objectstore_stack_with_tls_survives_a_killed_worker(server_factory, tmp_path):
    compose, base = require_docker()
    times = {}

    # the embedded cluster's dataset of the request: what the stack must give
    t0 = time.monotonic()
    embedded = server_factory(tmp_path / "embedded")
    reference = open_zarr(embedded.url, run_job(embedded.url, "basin", BASIN, timeout=300))
    embedded.stop()
    times["embedded"] = time.monotonic() - t0

    # the documented step: the cluster's pair, into the containers' environment as PEM text
    certs = tmp_path / "certs"
    subprocess.run([sys.executable, "-m", "rayduff.cli", "certs", str(certs)], cwd=REPO, check=True,
                   capture_output=True, timeout=60)
    cert, key = (certs / "tls-cert.pem").read_text(), (certs / "tls-key.pem").read_text()

    tag = secrets.token_hex(4)
    project, image, s3_image = f"rayduff-s3test-{tag}", f"rayduff:s3test-{tag}", f"rayduff-s3:s3test-{tag}"
    token = secrets.token_urlsafe(16)
    ports = {"RAYDUFF_SCHEDULER_PORT": free_port(), "RAYDUFF_SCHEDULER_HTTP_PORT": free_port(),
             "RAYDUFF_API_PORT": free_port(), "RAYDUFF_S3_PORT": free_port()}
    env = {**{k: v for k, v in os.environ.items() if not k.startswith(("RAYDUFF_", "DASK_", "AWS_"))},
           "RAYDUFF_TOKEN": token, "RAYDUFF_BASE_IMAGE": base, "RAYDUFF_IMAGE": image, "RAYDUFF_S3_IMAGE": s3_image,
           "RAYDUFF_BUCKET": BUCKET, "RAYDUFF_WORKERS": "2", "RAYDUFF_TLS_CERT": cert, "RAYDUFF_TLS_KEY": key,
           **AWS, **{k: str(v) for k, v in ports.items()}}
    url = f"http://127.0.0.1:{ports['RAYDUFF_API_PORT']}"
    scheduler = f"tls://127.0.0.1:{ports['RAYDUFF_SCHEDULER_PORT']}"
    endpoint = f"http://127.0.0.1:{ports['RAYDUFF_S3_PORT']}"
    auth = {"Authorization": f"Bearer {token}"}
    stack = [*compose, "-p", project, "-f", str(STACK_FILE)]
    client = None

    doc = yaml.safe_load(run([*stack, "config"], env, 60).stdout)
    assert set(doc["services"]) == {"s3", "scheduler", "worker", "api"}
    assert all(s["network_mode"] == "host" for s in doc["services"].values())

    t0 = time.monotonic()
    run([*stack, "build", "s3", "scheduler"], env, BUDGET_S - 200)  # the workers and the API share the image
    times["build"] = time.monotonic() - t0
    try:
        t0 = time.monotonic()
        run([*stack, "up", "-d", "--no-build"], env, 240)
        health = wait_for_workers(url, 2, timeout=180)
        times["up"] = time.monotonic() - t0
        assert health["scheduler"] == scheduler
        assert all(a.startswith("tls://127.0.0.1:") for a in health["worker_addresses"]), health
        ids = {name: run([*stack, "ps", "-q", name], env, 60).stdout.split() for name in doc["services"]}
        assert {name: len(v) for name, v in ids.items()} == {"s3": 1, "scheduler": 1, "worker": 2, "api": 1}

        # no shared volume: the API's ledger volume is the only volume or bind mount of the stack
        held = {(name, cid): [m for m in mounts(cid) if m["Type"] in ("volume", "bind")]
                for name, cids in ids.items() for cid in cids}
        assert {k[0]: [(m["Type"], m["Destination"]) for m in v] for k, v in held.items()} == {
            "s3": [], "scheduler": [], "worker": [], "api": [("volume", "/data")]}, held
        assert held[("api", ids["api"][0])][0]["Name"] == f"{project}_rayduff-ledger"
        all_ids = [cid for cids in ids.values() for cid in cids]
        sockets = listening(all_ids)
        assert {ip for ip, _ in sockets} == {"127.0.0.1"}, sockets
        for port in ports.values():
            assert ("127.0.0.1", port) in sockets, port

        # TLS: strangers are refused; the pair connects
        assert_refuses_strangers("127.0.0.1", ports["RAYDUFF_SCHEDULER_PORT"], cert)
        client = tls_client(scheduler, cert, key)
        assert sorted(client.scheduler_info()["workers"]) == sorted(health["worker_addresses"])
        worker_of = {}  # worker address → its container
        for cid in ids["worker"]:
            mine = {p for _, p in listening([cid])}
            worker_of.update({a: cid for a in health["worker_addresses"] if int(a.rsplit(":", 1)[1]) in mine})
        assert len(worker_of) == 2 and set(worker_of.values()) == set(ids["worker"])

        # the basin job; one worker container killed while it holds tasks of the job
        t0 = time.monotonic()
        r = httpx.post(f"{url}/processes/basin/execution", json={"inputs": BASIN}, headers=auth, timeout=30)
        assert r.status_code == 201, r.text
        job_id, total = r.json()["jobID"], r.json()["chunks"]
        assert total == 14
        killed = in_flight = None
        while time.monotonic() - t0 < 240 and killed is None:
            info = httpx.get(f"{url}/jobs/{job_id}", headers=auth, timeout=30).json()
            assert info["status"] in ("accepted", "running"), info
            if info["chunksDone"] >= 1:
                keys = {task_key(job_id, i): i for i in range(total)}
                held_by = {w: {keys[k] for k in ts if k in keys} for w, ts in client.processing().items()}
                busy = sorted(w for w, chunks in held_by.items() if chunks)
                if busy:
                    killed, in_flight = busy[0], held_by[busy[0]]
                    run(["docker", "kill", worker_of[killed]], env, 60)
                    done_at_kill = info["chunksDone"]
            time.sleep(0.3)
        assert killed is not None, "no worker held a task of the job after its first chunk"
        assert done_at_kill < total, "the job had ended before the kill"
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            info = httpx.get(f"{url}/jobs/{job_id}", params={"wait": 20}, headers=auth, timeout=40).json()
            if info["status"] in ("successful", "failed", "dismissed"):
                break
        assert info["status"] == "successful", info
        times["job"] = time.monotonic() - t0
        state = json.loads(run(["docker", "inspect", "-f", "{{json .State}}", worker_of[killed]], env, 60).stdout)
        assert not state["Running"] and state["ExitCode"] == 137  # killed, and not restarted by Docker
        (survivor,) = set(worker_of) - {killed}
        assert httpx.get(url + "/health", timeout=10).json()["worker_addresses"] == [survivor]

        # the tasks the killed worker held were computed again, by the survivor; the result is in the bucket
        store = JobStore(f"s3://{BUCKET}/jobs", job_id, {"endpoint_url": endpoint, "key": AWS["AWS_ACCESS_KEY_ID"],
                                                         "secret": AWS["AWS_SECRET_ACCESS_KEY"]})
        records = store.chunk_records()
        assert sorted(records) == list(range(total))
        by = {i: {rec.get("worker") for rec in recs} for i, recs in records.items()}
        assert all(by[i] & {killed, survivor} for i in in_flight), (in_flight, by)
        assert any(survivor in by[i] for i in in_flight), (in_flight, by)
        fs = s3fs.S3FileSystem(endpoint_url=endpoint, key=AWS["AWS_ACCESS_KEY_ID"],
                               secret=AWS["AWS_SECRET_ACCESS_KEY"], use_listings_cache=False)
        assert fs.exists(f"{BUCKET}/jobs/{job_id}/result.zarr/zarr.json")

        # equal to the embedded cluster's, every variable and coordinate, bit for bit
        ds = open_zarr(url, job_id, auth)
        assert set(ds.data_vars) == set(reference.data_vars) and ds.sizes == reference.sizes
        for name in [*reference.data_vars, *reference.coords]:
            np.testing.assert_array_equal(ds[name].values, reference[name].values, err_msg=name)
        assert ds["attractor"].values.max() >= 1  # the double well's two attractors were found
        print(f"objectstore stack stages (s): {json.dumps({k: round(v, 1) for k, v in times.items()})}; "
              f"killed {killed} at {done_at_kill}/{total} chunks done, holding chunks {sorted(in_flight)}")
    except BaseException:
        logs = run([*stack, "logs", "--no-color", "--tail", "40"], env, 60, check=False)
        print(logs.stdout[-8000:], logs.stderr[-2000:])
        raise
    finally:
        if client is not None:
            client.close()
        t0 = time.monotonic()
        run([*stack, "down", "-v", "--remove-orphans", "-t", "10"], env, 120, check=False)
        print(f"objectstore stack: down in {time.monotonic() - t0:.1f} s")
        # --no-prune keeps the untagged layers below, the build cache of the next run
        run(["docker", "rmi", "--no-prune", image, s3_image], env, 60, check=False)
