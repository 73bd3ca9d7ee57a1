"""Subcommands of ``wmds``."""
