"""The sub-commands of ``rayduff``: one module each, each with ``register(subparsers)`` (:mod:`rayduff.cli`)."""
