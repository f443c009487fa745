"""CLI plug-ins: each module exposes ``register(subparsers)`` (docs/contracts.md)."""
