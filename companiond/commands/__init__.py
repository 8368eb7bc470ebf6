"""CLI subcommands; see :mod:`companiond.cli` for the module contract."""
