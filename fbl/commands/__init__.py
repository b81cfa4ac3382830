"""Subcommands of the ``fbl`` command line, one module each."""
