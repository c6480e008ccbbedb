# dask-jobqueue's own config for `rayduff serve --cluster pbs` (docs/clusters.md).
jobqueue:
  pbs:
    name: rayduff-worker
    cores: 8
    processes: 8
    memory: 16GB
    walltime: "01:00:00"
    queue: workq
    account: myproject
    resource-spec: "select=1:ncpus=8:mem=16GB"
    job-script-prologue: ["source $HOME/rayduff-venv/bin/activate"]
    local-directory: $TMPDIR
    scheduler-options:       # the scheduler runs in the service's process, on the login node;
      dashboard_address: "127.0.0.1:8787"   # its dashboard on loopback (dask's default: every
                             # interface, no login); from your machine: ssh -L 8787:127.0.0.1:8787
