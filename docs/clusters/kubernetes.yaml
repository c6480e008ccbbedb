# dask-kubernetes' own config for `rayduff serve --cluster kubernetes` (docs/clusters.md): the
# operator must be installed in the cluster (helm install dask-kubernetes-operator ...).
kubernetes:
  name: rayduff
  namespace: rayduff
  image: ghcr.io/example/rayduff:0.1.0   # the service's own image: the same code hash
  worker-command: "dask worker --nthreads 1"
  resources:
    requests: {cpu: "1", memory: 2Gi}
    limits: {cpu: "1", memory: 2Gi}
  env:
    AWS_ENDPOINT_URL: http://minio.rayduff:9000
