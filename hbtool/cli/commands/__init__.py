"""One module per ``hbtool`` subcommand; each provides ``register(subparsers)``."""
