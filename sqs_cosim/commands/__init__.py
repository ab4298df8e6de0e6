"""Subcommands of the `sqs-cosim` CLI, one module per area."""
