"""The cluster set-ups of docs/clusters.md (issue 24 item 4), built from the example configs in
docs/clusters/ without a batch system or a Kubernetes cluster: the SLURM and PBS job scripts that
dask-jobqueue generates carry the config's directives and the workers' --lifetime flags, and the
``DaskCluster`` resource that dask-kubernetes' ``make_cluster_spec`` builds carries the image,
resources, environment and the lifetime in the worker command.

A jobqueue cluster starts its scheduler in this process (on loopback here, by the config's
``scheduler-options``) and submits no job until it is scaled: ``job_script()`` only writes one.
"""

from __future__ import annotations

import dask
import dask_jobqueue  # noqa: F401  (imported first: it adds its defaults to dask's config, which a config.set would undo)
import dask_kubernetes.operator  # noqa: F401  (the same)
import psutil
import pytest
import yaml

from conftest import REPO
from service.clusters import jobqueue_cluster, kubernetes_spec
from service.config import Settings

EXAMPLES = REPO / "docs" / "clusters"
LIFETIME = {"worker_lifetime": "55m", "worker_lifetime_stagger": "4m"}


def listening_here() -> set[tuple[str, int]]:
    """The (address, port) pairs this process listens on (TCP)."""
    return {(c.laddr.ip, c.laddr.port) for c in psutil.Process().net_connections(kind="tcp")
            if c.status == psutil.CONN_LISTEN}


def example(name: str, section: str, **extra) -> dict:
    """The example config of ``docs/clusters/<name>.yaml`` as dotted keys (so that ``dask.config.set``
    keeps the library's defaults of the keys it does not name)."""
    cfg = yaml.safe_load((EXAMPLES / f"{name}.yaml").read_text())
    for part in section.split("."):
        cfg = cfg[part]
    return {f"{section}.{key}": value for key, value in {**cfg, **extra}.items()}


@pytest.mark.live  # starts the cluster's scheduler (in process, loopback)
@pytest.mark.parametrize("kind, directives", [
    ("slurm", ["#SBATCH -J rayduff-worker", "#SBATCH -p compute", "#SBATCH -A myproject", "#SBATCH -n 1",
               "#SBATCH --cpus-per-task=8", "#SBATCH --mem=15G", "#SBATCH -t 01:00:00", "#SBATCH --exclusive"]),
    ("pbs", ["#PBS -N rayduff-worker", "#PBS -q workq", "#PBS -A myproject", "#PBS -l select=1:ncpus=8:mem=16GB",
             "#PBS -l walltime=01:00:00"]),
])
def test_the_job_script_of_the_example_config(kind, directives):
    config = example(kind, f"jobqueue.{kind}")
    options = config[f"jobqueue.{kind}.scheduler-options"]
    # the example's dashboard is on loopback (dask's default is every interface, with no login)
    assert options == {"dashboard_address": "127.0.0.1:8787"}
    # every server a test starts listens on loopback only: the scheduler too (on a login node
    # its workers must reach it, so the example leaves its host to dask)
    config[f"jobqueue.{kind}.scheduler-options"] = {**options, "host": "127.0.0.1"}
    before = listening_here()
    with dask.config.set(config):
        cluster = jobqueue_cluster(kind, Settings(cluster=kind, **LIFETIME))
        try:
            opened = listening_here() - before
            script = cluster.job_script()
        finally:
            cluster.close()
    assert len(opened) == 2 and {ip for ip, _ in opened} == {"127.0.0.1"}, opened  # the scheduler, its dashboard
    lines = script.splitlines()
    for directive in directives:
        assert directive in lines, f"{directive!r} not in:\n{script}"
    assert "source $HOME/rayduff-venv/bin/activate" in lines
    (command,) = [line for line in lines if "distributed.cli.dask_worker" in line]
    assert "--nthreads 1 " in command and "--nworkers 8 " in command and "--lifetime 55m --lifetime-stagger 4m" in command
    assert "tcp://127.0.0.1:" in command


def test_the_daskcluster_resource_of_the_example_config():
    with dask.config.set(example("kubernetes", "kubernetes")):
        spec = kubernetes_spec(Settings(cluster="kubernetes", adapt_minimum=1, adapt_maximum=20, **LIFETIME))
    assert spec["apiVersion"] == "kubernetes.dask.org/v1" and spec["kind"] == "DaskCluster"
    assert spec["metadata"]["name"] == "rayduff"
    worker = spec["spec"]["worker"]
    assert worker["replicas"] == 1
    (container,) = worker["spec"]["containers"]
    assert container["image"] == "ghcr.io/example/rayduff:0.1.0"
    assert container["args"][:7] == ["dask", "worker", "--nthreads", "1", "--lifetime", "55m", "--lifetime-stagger"]
    assert container["resources"]["limits"] == {"cpu": "1", "memory": "2Gi"}
    assert {"name": "AWS_ENDPOINT_URL", "value": "http://minio.rayduff:9000"} in container["env"]
    (scheduler,) = spec["spec"]["scheduler"]["spec"]["containers"]
    assert scheduler["image"] == "ghcr.io/example/rayduff:0.1.0"
