"""Arguments several commands share: the scenario, its ``--set`` overrides, ``--out``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from hil_bridge import config

if TYPE_CHECKING:
    from hil_bridge.config import Config

RUNS_DIR = Path("runs")  # default parent of a run's output directory


def add_scenario(parser: argparse.ArgumentParser, set_help: str | None = None) -> None:
    """The SCENARIO positional and the repeatable ``--set KEY=VALUE``."""
    parser.add_argument(
        "scenario", help=f"built-in name ({', '.join(config.builtin_names())}) or a TOML file"
    )
    add_overrides(parser, set_help)


def add_overrides(parser: argparse.ArgumentParser, set_help: str | None = None) -> None:
    """The repeatable ``--set KEY=VALUE``."""
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=set_help or "override one scenario parameter (repeatable); see `tasr-fil params`",
    )


def load_scenario(args: argparse.Namespace) -> Config:
    """The scenario the arguments name, with their overrides applied (validated)."""
    return config.load(args.scenario).with_overrides(args.overrides)


def default_out(cfg: Config) -> Path:
    """``runs/<scenario name>`` (the config refuses a name that is not a slug)."""
    return RUNS_DIR / cfg.name
