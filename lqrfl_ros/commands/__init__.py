"""Subcommands of ``lqrfl``; each module has ``register(subparsers)``."""
