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
