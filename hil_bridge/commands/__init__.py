"""The ``tasr-fil`` sub-commands, one module each.

Every module exposes ``add_arguments(parser)`` and ``run(args) -> int`` and is imported only
when its command is chosen (the registry is :data:`hil_bridge.cli.COMMANDS`). A command
module imports its heavy machinery (the modes, the firmware, matplotlib) where it runs, so
that ``tasr-fil CMD --help`` stays quick.
"""
