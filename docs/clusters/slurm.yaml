# dask-jobqueue's own config for `rayduff serve --cluster slurm` (docs/clusters.md): copy it to
# ~/.config/dask/jobqueue.yaml (or point DASK_CONFIG at its folder) and adjust queue and account.
jobqueue:
  slurm:
    name: rayduff-worker
    cores: 8                 # one job: 8 cores ...
    processes: 8             # ... as 8 single-threaded worker processes (the kernels are serial)
    memory: 16GB
    walltime: "01:00:00"     # rayduff serve --worker-lifetime 55m --worker-lifetime-stagger 4m ends each earlier
    queue: compute
    account: myproject
    job-extra-directives: ["--exclusive"]
    job-script-prologue: ["source $HOME/rayduff-venv/bin/activate"]
    local-directory: $TMPDIR
    scheduler-options:       # the scheduler runs in the service's process, on the login node;
      dashboard_address: "127.0.0.1:8787"   # its dashboard on loopback (dask's default: every
                             # interface, no login); from your machine: ssh -L 8787:127.0.0.1:8787
