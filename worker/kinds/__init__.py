"""The scan kinds, one module each (one concept each: its axes, options, variables, computation, plot).

Nothing else lives here: what the kinds share is :mod:`worker.kind_support`, the registry that
names them is :mod:`worker.registry`, the figure dispatch :mod:`worker.figures`. A new kind is
one module here plus one line in :data:`worker.registry.BUILT_IN`, or, outside the repository,
one module plus one entry point in the group ``rayduff.kinds``.
"""
