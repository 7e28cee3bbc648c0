"""``tasr-fil params``: the declared scenario parameters, one line each.

Reads the parameter table only (:data:`hil_bridge.config.PARAMS`): no run machinery is
imported.
"""

from __future__ import annotations

import argparse

from hil_bridge.config import PARAMS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """No options."""


def run(args: argparse.Namespace) -> int:
    """Print one line per parameter: key, default, allowed values, description."""
    width = max(len(p.key) for p in PARAMS)
    for p in PARAMS:
        default = "(derived)" if p.default is None else repr(p.default)
        print(f"{p.key:<{width}}  default {default}; {p.allowed()}. {p.description}")
    return 0
