"""``tasr-fil vectors SCENARIO --out DIR [--set key=value ...]``: export golden vectors.

Runs the scenario's closed loop in process (ideal actuators) with the fixed-point firmware
and writes every tick's integer inputs, outputs and state (``vectors.csv`` +
``manifest.json``, format in :mod:`firmware_py.stm32.vectors` and ``docs/fixed_point.md``),
so that a C build of the control law can be unit-tested against them bit for bit. The
output directory is checked before the run.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from firmware_py.stm32.binding import FixedControlLaw
from firmware_py.stm32.vectors import load_vectors, replay, write_vectors
from hil_bridge import assembly, outputs
from hil_bridge.commands._args import add_scenario, load_scenario
from hil_bridge.config import Config
from hil_bridge.errors import ScenarioError
from hil_bridge.modes import inprocess

EXIT_MISMATCH = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Scenario, overrides, output directory."""
    add_scenario(parser)
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument(
        "--no-check", action="store_true", help="skip re-running the vectors through the core"
    )


def fixed_scenario(cfg: Config) -> Config:
    """The scenario with firmware = fixed: golden vectors are the fixed-point law's."""
    return cfg.with_overrides(["firmware=fixed"])


def trace_run(cfg: Config) -> FixedControlLaw:
    """Run the in-process loop with a tracing fixed-point law; return the law and its trace.

    Same planner, plant, disturbance, sensors and tick order as any in-process run: the
    law is the registry's ``fixed`` one (:func:`hil_bridge.assembly.make_control_law`),
    with tracing on, handed to :func:`hil_bridge.modes.inprocess.run`.
    """
    if cfg.actuators != "ideal":
        raise ScenarioError(
            "actuators",
            cfg.actuators,
            "'ideal' (golden vectors cover the control law with the saturated τ applied)",
        )
    law = assembly.make_control_law(cfg)
    if type(law) is not FixedControlLaw:
        raise ScenarioError("firmware", cfg.firmware, "'fixed' with ideal actuators")
    law.trace = []
    inprocess.run(cfg, law=law)
    return law


def run(args: argparse.Namespace) -> int:
    """Run, export, re-check."""
    cfg = fixed_scenario(load_scenario(args))
    outputs.prepare_dir(args.out)  # refused before the run, not after it
    t0 = time.perf_counter()
    law = trace_run(cfg)
    assert law.trace is not None
    info = {"name": cfg.name, "source": cfg.source, "parameters": cfg.to_dict()}
    csv_path, man_path = write_vectors(args.out, law.trace, law.params, info)
    wall = time.perf_counter() - t0
    print(f"{len(law.trace)} ticks of {cfg.name} ({cfg.controller}) in {wall:.1f} s")
    print(f"  {csv_path}\n  {man_path}")
    if not args.no_check:
        bad = replay(load_vectors(args.out))
        if bad:
            first = bad[0]
            print(
                f"replay MISMATCH at tick {first.tick}, {first.column}: "
                f"expected {first.expected}, got {first.got} ({len(bad)} shown)"
            )
            return EXIT_MISMATCH
        print("replay through the Python core: bit-for-bit identical")
    return 0
