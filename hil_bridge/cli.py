"""The ``tasr-fil`` command line.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int``; this module only registers them (a small registry, not if/elif).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from firmware_py.errors import FirmwareError
from hil_bridge.errors import BridgeError, RecordingInterrupted
from protocols.errors import ProtocolError
from sim_plant.errors import PlantError

# name → (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("hil_bridge.cmd_run", "run one closed-loop scenario and write its outputs"),
    "reproduce": ("hil_bridge.reproduce", "reproduce the paper's Tables 2-4 and figures"),
    "params": ("hil_bridge.cmd_params", "list every scenario parameter with range and unit"),
    "icd": ("protocols.icd", "render or check the interface control document"),
    "inspect": ("hil_bridge.cmd_inspect", "summarize a run's recording; recover a truncated one"),
    "replay": ("hil_bridge.cmd_replay", "replay a recording through the firmware, bit for bit"),
    "vectors": ("hil_bridge.cmd_vectors", "export fixed-point golden vectors of a scenario"),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="tasr-fil",
        description="Firmware-in-the-loop emulator of the TASR amphibious spherical robot.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(handler=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    args = build_parser().parse_args(argv)
    try:
        code: int = args.handler(args)
    except RecordingInterrupted as exc:
        print(f"tasr-fil {args.command}: {exc}", file=sys.stderr)
        return 128 + exc.signum
    except (BridgeError, FirmwareError, PlantError, ProtocolError) as exc:
        print(f"tasr-fil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tasr-fil {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
