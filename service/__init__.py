"""The rayduff server: the FastAPI application, its routes, the SQLite ledger, the dask executor, result serving.

Start it with ``rayduff serve`` (:mod:`rayduff.commands.serve`) or build the app with
:func:`service.app.create_app`. The Python client is the user-facing package, ``rayduff``.
"""
