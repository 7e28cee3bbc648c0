"""``tasr-fil vectors SCENARIO --out DIR [--set key=value ...]``: export golden vectors.

Runs the scenario's closed loop (ideal actuators) with the fixed-point firmware and writes
every tick's integer inputs, outputs and state (``vectors.csv`` + ``manifest.json``, format
in :mod:`firmware_py.stm32.vectors` and ``docs/fixed_point.md``), so that a C build of the
control law can be unit-tested against them bit for bit.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.binding import FixedControlLaw
from firmware_py.stm32.vectors import load_vectors, replay, write_vectors
from hil_bridge import closed_loop, scenario
from hil_bridge.errors import ScenarioError
from hil_bridge.scenario import Scenario
from sim_plant.plant import Plant


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Scenario, overrides, output directory."""
    parser.add_argument(
        "scenario", help=f"built-in name ({', '.join(scenario.builtin_names())}) or a TOML file"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one scenario parameter (repeatable); see `tasr-fil params`",
    )
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument(
        "--no-check", action="store_true", help="skip re-running the vectors through the core"
    )


def fixed_scenario(scn: Scenario) -> Scenario:
    """The scenario with firmware = fixed: golden vectors are the fixed-point law's."""
    return scn.with_overrides(["firmware=fixed"])


def trace_run(scn: Scenario) -> FixedControlLaw:
    """Run the closed loop as :func:`closed_loop.run` does, keeping every tick's integers.

    Same planner, plant, disturbance, sensors and tick order as the runner's ideal-actuator
    path; the firmware is the registry's ``fixed`` one, with tracing on.
    """
    if scn["actuators"] != "ideal":
        raise ScenarioError(
            "actuators",
            scn["actuators"],
            "'ideal' (golden vectors cover the control law with the saturated τ applied)",
        )
    fw = closed_loop.make_firmware(scn)
    if type(fw) is not FixedControlLaw:
        raise ScenarioError("firmware", scn["firmware"], "'fixed' with ideal actuators")
    fw.trace = []
    planner = closed_loop.make_planner(scn)
    plant = Plant(
        closed_loop.make_plant_params(scn),
        closed_loop.initial_pose(scn, planner),
        closed_loop.make_disturbance(scn),
        substep_us=scn["plant.substep_us"],
    )
    sensors = closed_loop.make_sensors(scn)
    for k in range(planner.tick_count):
        t_us = k * CONTROL_PERIOD_US
        meas = closed_loop._measure(sensors, t_us, plant.state)
        act = fw.tick(meas, planner.reference(t_us)).applied
        plant.step(act.tau_u, act.tau_w, act.tau_r, CONTROL_PERIOD_US)
    return fw


def run(args: argparse.Namespace) -> int:
    """Run, export, re-check."""
    scn = fixed_scenario(scenario.load(args.scenario).with_overrides(args.overrides))
    t0 = time.perf_counter()
    fw = trace_run(scn)
    assert fw.trace is not None
    info = {"name": scn["name"], "source": scn.source, "parameters": scn.to_dict()}
    csv_path, man_path = write_vectors(args.out, fw.trace, fw.params, info)
    wall = time.perf_counter() - t0
    print(f"{len(fw.trace)} ticks of {scn['name']} ({scn['controller']}) in {wall:.1f} s")
    print(f"  {csv_path}\n  {man_path}")
    if not args.no_check:
        bad = replay(load_vectors(args.out))
        if bad:
            first = bad[0]
            print(
                f"replay MISMATCH at tick {first.tick}, {first.column}: "
                f"expected {first.expected}, got {first.got} ({len(bad)} shown)"
            )
            return 1
        print("replay through the Python core: bit-for-bit identical")
    return 0
