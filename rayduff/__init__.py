"""rayduff — parameter scans of the modified Rayleigh–Duffing oscillator, from Python and the shell.

The user-facing package: the client of a rayduff service (:class:`Client`, :class:`Job`), the
errors it raises, the ``rayduff`` command line and the paper reproduction. It talks to the
server over HTTP only: ``import rayduff`` loads neither numba, dask, fastapi nor the server
(``service``); the ``serve`` and ``paper --serve`` commands import the server to start it.

    >>> import rayduff
    >>> job = rayduff.Client("http://127.0.0.1:8000").submit(
    ...     "lyapunov", params={"x0": 0.0, "v0": 0.0}, axes={"F": (0, 3, 60)})
    >>> ds = job.wait().dataset()

The public API is assembled here from each module's ``__all__``.
"""

from .client import *  # noqa: F401,F403
from .client import __all__ as _client_all
from .errors import *  # noqa: F401,F403
from .errors import __all__ as _errors_all
from .parsing import *  # noqa: F401,F403
from .parsing import __all__ as _parsing_all
from .version import __version__

__all__ = ["__version__", *_client_all, *_errors_all, *_parsing_all]
