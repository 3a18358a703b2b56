"""Subcommands of the ``groundtune`` command line, one module each (see :mod:`groundtune.cli`)."""
