from .client import (  # noqa: F401  (the Python client)
    Client, Job, JobFailed, JobNotFinished, ProblemError, RayduffError, ServerBusy)
