"""What the scan kinds share, below them: the ``Kind`` base, simulation and orbit helpers, dataset reading, branches, plot helpers, a map's attractors.

The kinds themselves live one module each in :mod:`worker.kinds`; the registry that names them
is :mod:`worker.registry`, the figure dispatch :mod:`worker.figures`. Nothing here imports a
kind or the registry.
"""
