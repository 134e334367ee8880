"""The ``drake-collab`` command: its subcommands and the ``make demo`` quick start."""
