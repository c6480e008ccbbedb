"""The service's dask cluster, by ``--cluster`` (setting ``RAYDUFF_CLUSTER``; docs/clusters.md).

* ``local`` (the default): an embedded ``LocalCluster`` on loopback, ``workers`` processes;
* a scheduler address (``tcp://HOST:8786``; ``--scheduler`` is its alias): no cluster started,
  the service connects to it and whoever runs that scheduler starts its workers
  (``rayduff worker ADDRESS``);
* ``slurm`` / ``pbs``: dask-jobqueue's ``SLURMCluster`` / ``PBSCluster``, each worker a batch job;
* ``kubernetes``: dask-kubernetes' operator ``KubeCluster``, a ``DaskCluster`` resource.

DESIGN CHOICE: every cluster but ``local`` is configured by its library's own dask config
(``jobqueue.slurm``, ``jobqueue.pbs``, ``kubernetes``: a YAML file in ``~/.config/dask/`` or
``DASK_CONFIG``), not by settings of ours: queue, account, cores, memory, walltime, image and
namespace are the library's, documented there, and an HPC site's existing file works as it is.
The service adds only what is its own: adaptive scaling (``adapt_minimum``/``adapt_maximum``,
dask's ``adapt``) and the workers' ``--lifetime`` / ``--lifetime-stagger``, so a walltime ends a
worker gracefully (its tasks moved to the others) rather than by a kill.

The two libraries are optional extras (``rayduff[hpc]``, ``rayduff[kubernetes]``), imported only
when chosen; missing, the service refuses to start with a one-line error naming the extra.
"""

from __future__ import annotations

import getpass
import importlib
import logging
import uuid

import dask
from distributed import LocalCluster

from service.config import Settings
from service.dask_settings import apply_embedded_defaults

__all__ = ["ClusterUnavailable", "require", "lifetime_args", "start_cluster", "jobqueue_cluster", "kubernetes_spec",
           "kubernetes_cluster", "adapt"]

log = logging.getLogger("rayduff.clusters")


class ClusterUnavailable(RuntimeError):
    """The chosen cluster's library is not installed: one line naming the extra that installs it."""


def require(settings: Settings) -> None:
    """:class:`ClusterUnavailable` where the chosen cluster's library is not installed (checked
    by ``rayduff serve`` before it starts, so the refusal is one line, not a traceback)."""
    if settings.cluster in ("slurm", "pbs"):
        _optional("dask_jobqueue", settings.cluster, "hpc")
    elif settings.cluster == "kubernetes":
        _optional("dask_kubernetes.operator", "kubernetes", "kubernetes")


def lifetime_args(settings: Settings) -> list[str]:
    """The ``dask worker`` flags of the workers' lifetime (none where it is not set)."""
    out = []
    if settings.worker_lifetime:
        out += ["--lifetime", settings.worker_lifetime]
        if settings.worker_lifetime_stagger:
            out += ["--lifetime-stagger", settings.worker_lifetime_stagger]
    return out


def start_cluster(settings: Settings):
    """The cluster ``settings.cluster`` names, started (not scaled: :func:`adapt`); None for a
    scheduler address, which the service connects to instead."""
    if settings.cluster_address:
        return None
    if settings.cluster == "local":
        return _local_cluster(settings)
    if settings.cluster in ("slurm", "pbs"):
        return jobqueue_cluster(settings.cluster, settings)
    return kubernetes_cluster(settings)


def _optional(module: str, kind: str, extra: str):
    """The optional library ``module`` that cluster ``kind`` needs (imported only when chosen),
    or :class:`ClusterUnavailable` naming the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ClusterUnavailable(f"cluster {kind}: {module.split('.')[0].replace('_', '-')} is not installed "
                                 f"(pip install 'rayduff[{extra}]')") from None


def _local_cluster(settings: Settings):
    apply_embedded_defaults()
    lifetime = {}
    if settings.worker_lifetime:
        # DESIGN CHOICE: a local worker that reaches its lifetime is restarted by its nanny
        # (dask's lifetime_restart): a batch system starts a new job in its place, here nothing
        # else would, and a fixed-size cluster would be one worker smaller each time
        lifetime = {"lifetime": settings.worker_lifetime, "lifetime_restart": True,
                    "lifetime_stagger": settings.worker_lifetime_stagger or "0s"}
    n_workers = 0 if settings.adapt_maximum is not None else settings.workers
    log.info("starting a LocalCluster of %s worker processes", n_workers if n_workers else "adaptive")
    return LocalCluster(n_workers=n_workers, threads_per_worker=settings.threads_per_worker, processes=True,
                        host="127.0.0.1", dashboard_address=None, silence_logs=logging.WARNING, **lifetime)


def jobqueue_cluster(kind: str, settings: Settings):
    """dask-jobqueue's cluster of ``kind`` (``slurm``, ``pbs``) from its config ``jobqueue.<kind>``,
    the lifetime flags added to the config's ``worker-extra-args``. It submits no job until scaled."""
    dask_jobqueue = _optional("dask_jobqueue", kind, "hpc")
    cls = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}[kind]
    extra = list(dask.config.get(f"jobqueue.{kind}.worker-extra-args", None) or [])
    log.info("starting a dask-jobqueue %s cluster (config jobqueue.%s)", cls.__name__, kind)
    return cls(worker_extra_args=extra + lifetime_args(settings))


def kubernetes_spec(settings: Settings) -> dict:
    """The ``DaskCluster`` resource (dask-kubernetes' ``make_cluster_spec``) from the config
    ``kubernetes`` (name, image, resources, env, worker-command), the lifetime flags added to
    the worker command; built without a Kubernetes cluster."""
    operator = _optional("dask_kubernetes.operator", "kubernetes", "kubernetes")
    cfg = dask.config.get("kubernetes")
    command = cfg.get("worker-command") or "dask-worker"
    command = command.split(" ") if isinstance(command, str) else list(command)
    name = str(cfg.get("name") or "rayduff").format(user=getpass.getuser(), uuid=uuid.uuid4().hex[:10])
    return operator.make_cluster_spec(name=name, image=cfg.get("image"), resources=cfg.get("resources") or None,
                                      env=cfg.get("env") or None, worker_command=command + lifetime_args(settings),
                                      n_workers=settings.adapt_minimum or 0)


def kubernetes_cluster(settings: Settings):
    """dask-kubernetes' operator ``KubeCluster`` of :func:`kubernetes_spec` (needs the operator
    installed in the Kubernetes cluster, and its credentials here)."""
    spec = kubernetes_spec(settings)
    operator = _optional("dask_kubernetes.operator", "kubernetes", "kubernetes")
    log.info("creating the DaskCluster %s (config kubernetes)", spec["metadata"]["name"])
    return operator.KubeCluster(custom_cluster_spec=spec, namespace=dask.config.get("kubernetes.namespace", None))


def adapt(cluster, settings: Settings) -> None:
    """Make ``cluster`` adaptive between ``adapt_minimum`` and ``adapt_maximum`` (dask's adapt:
    it grows with the queued work and retires idle workers); nothing where no maximum is set."""
    if cluster is None or settings.adapt_maximum is None:
        return
    minimum = settings.adapt_minimum or 0
    log.info("adaptive cluster: %d to %d workers", minimum, settings.adapt_maximum)
    cluster.adapt(minimum=minimum, maximum=settings.adapt_maximum)
