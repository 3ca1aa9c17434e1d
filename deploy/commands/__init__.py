"""Subcommands of ``comets``: one module each, with ``register(subparsers)``."""
