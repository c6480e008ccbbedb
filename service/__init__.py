from .client import Client, Job, JobFailed, ProblemError, RayduffError  # noqa: F401  (the Python client)
