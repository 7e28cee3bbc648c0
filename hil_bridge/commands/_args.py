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


def add_faults(parser: argparse.ArgumentParser) -> None:
    """The repeatable ``--fault TARGET:KIND@START[+DURATION][,key=value...]``."""
    parser.add_argument(
        "--fault",
        dest="faults",
        action="append",
        default=[],
        metavar="TARGET:KIND@START[+DURATION][,K=V]",
        help="inject a catalogue fault (repeatable), e.g. imu.yaw:stuck@30+5; see "
        "`tasr-fil faults --list`",
    )


def add_state(parser: argparse.ArgumentParser) -> None:
    """``--state DIR``: the nodes' persistent storage (the ``clock.state_dir`` key)."""
    parser.add_argument(
        "--state",
        metavar="DIR",
        default=None,
        help="the nodes' persistent storage (signing time): start from what an earlier run "
        "left there, leave this run's there (sets clock.state_dir)",
    )


def load_scenario(args: argparse.Namespace) -> Config:
    """The scenario the arguments name, with their overrides (and ``--state``) applied."""
    cfg = config.load(args.scenario).with_overrides(args.overrides)
    cfg = cfg.with_faults(getattr(args, "faults", []))
    state = getattr(args, "state", None)
    return cfg if state is None else cfg.with_overrides([f"clock.state_dir={state}"])


def default_out(cfg: Config) -> Path:
    """``runs/<scenario name>`` (the config refuses a name that is not a slug)."""
    return RUNS_DIR / cfg.name
