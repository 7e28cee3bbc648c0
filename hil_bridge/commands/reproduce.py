"""``tasr-fil reproduce [--out DIR]``: the paper's Tables 2-4, TD accuracy and running time.

Every number in the report is computed by running the closed loop here; the paper's
values (SPEC §8) are printed beside them for comparison. The nominal damping coefficients
a1..c2 are not the paper's (they are not recoverable from it), so absolute values differ;
the shape to check is: TDs-LESO-BSC insensitive to β, and far better than BSC at β = 5,
above all in heave.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_py.reference.params import ControllerKind, ControllerParams
from firmware_py.signals import CONTROL_PERIOD_S, Measurement, Reference
from firmware_py.stm32.chain import FixedControlChain, LesoInput
from firmware_py.tick import FloatFirmware, TickFirmware
from hil_bridge import assembly, config, full_chain
from hil_bridge.modes import inprocess, lockstep
from hil_bridge.outputs import prepare_dir, write_json
from hil_bridge.summary import RunResult

AXES = ("x", "y", "z", "theta")

# SPEC §8: the paper's RMS errors [m, m, m, rad]
PAPER: dict[str, dict[str, float]] = {
    "table2_beta1": {"x": 0.001, "y": 0.015, "z": 0.000, "theta": 0.006},
    "table2_beta3": {"x": 0.002, "y": 0.022, "z": 0.001, "theta": 0.007},
    "table2_beta5": {"x": 0.002, "y": 0.023, "z": 0.004, "theta": 0.007},
    "table3_tds-leso-bsc": {"x": 0.002, "y": 0.023, "z": 0.004, "theta": 0.007},
    "table3_bsc": {"x": 0.037, "y": 0.061, "z": 0.470, "theta": 0.009},
    "table4_tds-leso-bsc": {"x": 0.010, "y": 0.035, "z": 0.291, "theta": 0.020},
    "table4_bsc": {"x": 0.148, "y": 0.068, "z": 4.541, "theta": 0.023},
}
PAPER_TD_RMS = {"u_d": 0.0015, "r_d": 1e-5}  # [m/s², rad/s²] paper Sec. 4.1
PAPER_RUNNING_TIME_S = {"with_tds": 0.701, "without_tds": 0.924}  # MATLAB 2015a, i7 3.6 GHz


@dataclass
class Row:
    """One row of a table: a run and the paper's numbers for it."""

    table: str
    label: str
    overrides: tuple[str, ...]
    paper_key: str | None
    result: RunResult | None = None
    law: Callable[[config.Config], TickFirmware] | None = None  # instead of the scenario's
    firmware: TickFirmware | None = None  # the law the row ran with, when ``law`` is set
    variant: str = full_chain.AS_BUILT  # the full chain's allocation

    def to_json(self) -> dict[str, Any]:
        """The row as tables.json stores it."""
        assert self.result is not None
        s = self.result.summary.as_dict()
        return {
            "label": self.label,
            "controller": s["controller"],
            "firmware": s["firmware"],
            "actuators": s["actuators"],
            "trajectory": s["trajectory"],
            "beta": s["beta"],
            "duration_s": s["duration_s"],
            "rms": s["rms"],
            "rms_settled": s["rms_settled"],
            "saturated_fraction": {ch: s["tau"][ch]["saturated_fraction"] for ch in "uwr"},
            "allocation_reduced_fraction": (
                s["allocation"]["fraction_reduced"] if "allocation" in s else None
            ),
            "paper": PAPER.get(self.paper_key) if self.paper_key else None,
            **{k: v for k, v in s.items() if k in ("allocation", "link_settings")},
            **({"variant": self.variant} if self.law is not None else {}),
        }


# The paper simulates ideal sensors: its tables are reproduced without the quantization of
# the wire (1e-4 rad IMU yaw, 1 mm depth) that the firmware-in-the-loop runs have.
IDEAL_SENSORS = ("sensors.yaw_quantization_rad=0", "sensors.depth_quantization_m=0")


def base_rows() -> list[Row]:
    """The rows of Tables 2-4 (ideal actuators and sensors, float golden model)."""
    f = "firmware=float"
    rows = [
        Row("table2", f"spiral β={b}", (f, f"beta={b}", *IDEAL_SENSORS), f"table2_beta{b}")
        for b in (1, 3, 5)
    ]
    for ctl in ("tds-leso-bsc", "bsc"):
        rows.append(
            Row(
                "table3",
                f"spiral β=5 {ctl}",
                (f, "beta=5", f"controller={ctl}", *IDEAL_SENSORS),
                f"table3_{ctl}",
            )
        )
    for ctl in ("tds-leso-bsc", "bsc"):
        rows.append(
            Row(
                "table4",
                f"raster β=5 {ctl}",
                (f, "beta=5", f"controller={ctl}", *IDEAL_SENSORS),
                f"table4_{ctl}",
            )
        )
    return rows


# Later stages (full actuator chain) add rows here.
EXTRA_ROWS: list[Callable[[], Iterable[Row]]] = []


def _scenario_for(row: Row) -> config.Config:
    name = "raster" if row.table == "table4" or "raster" in row.label else "spiral"
    return config.load(name).with_overrides(
        ("output.figures=false", "mode=inprocess", *row.overrides)
    )


def run_row(row: Row) -> RunResult:
    """Run one row: in-process, or firmware-in-the-loop when the row says mode=lockstep."""
    scn = _scenario_for(row)
    if scn.mode == "lockstep":
        return lockstep.run(scn, None, None).run
    row.firmware = row.law(scn) if row.law is not None else None
    return inprocess.run(scn, law=row.firmware)


def fixed_point_rows() -> list[Row]:
    """Tables 3-4 again with the fixed-point STM32 firmware (ideal actuators)."""
    rows = []
    for table, what in (("table3", "spiral"), ("table4", "raster")):
        for ctl in ("tds-leso-bsc", "bsc"):
            rows.append(
                Row(
                    f"{table}_fixed",
                    f"{what} β=5 {ctl} fixed-point",
                    ("firmware=fixed", "beta=5", f"controller={ctl}", *IDEAL_SENSORS),
                    f"{table}_{ctl}",
                )
            )
    return rows


def full_chain_rows() -> list[Row]:
    """Tables 3-4 with the full actuator chain: allocation → PWM → jets and servos."""
    rows = []
    for table, what in (("table3", "spiral"), ("table4", "raster")):
        for ctl in ("tds-leso-bsc", "bsc"):
            rows.append(
                Row(
                    f"{table}_full",
                    f"{what} β=5 {ctl} full chain",
                    (
                        "firmware=fixed",
                        "actuators=full",
                        "beta=5",
                        f"controller={ctl}",
                        *IDEAL_SENSORS,
                    ),
                    f"{table}_{ctl}",
                    law=full_chain.chain_law(),
                )
            )
    rows.append(
        Row(
            "table3_full",
            "spiral β=1 tds-leso-bsc full chain",
            ("firmware=fixed", "actuators=full", "beta=1", *IDEAL_SENSORS),
            "table2_beta1",
        )
    )
    return rows


def full_chain_experiment_rows() -> list[Row]:
    """The full chain at β = 5 with the allocation before the reversal hold, and the
    controlled experiments (docs/actuators.md §8): one thing changed per row."""
    full = ("firmware=fixed", "actuators=full", "beta=5", *IDEAL_SENSORS)
    rows = []
    for what in ("spiral", "raster"):
        for ctl in ("tds-leso-bsc", "bsc"):
            rows.append(
                Row(
                    "full_chain_experiments",
                    f"{what} β=5 {ctl} full chain",
                    (*full, f"controller={ctl}"),
                    None,
                    law=full_chain.chain_law(full_chain.MEMORYLESS_ALLOCATION),
                    variant=full_chain.BEFORE,
                )
            )
    experiments = (
        ("no reversal hold, ε = 0", full_chain.chain_law(full_chain.NO_HOLD_ALLOCATION)),
        ("LESO fed the command", full_chain.chain_law(leso_input=LesoInput.COMMAND)),
        ("surge before heave", full_chain.chain_law(full_chain.SURGE_FIRST_ALLOCATION)),
    )
    for variant, law in experiments:
        rows.append(
            Row(
                "full_chain_experiments",
                "spiral β=5 tds-leso-bsc full chain",
                (*full, "controller=tds-leso-bsc"),
                None,
                law=law,
                variant=variant,
            )
        )
    return rows


def link_rows() -> list[Row]:
    """The fixed-point firmware over the default links (FIL, lockstep) against in-process."""
    rows = []
    for what, beta in (("spiral", 1), ("spiral", 5), ("raster", 5)):
        for mode, label in (("inprocess", "in-process"), ("lockstep", "FIL, default links")):
            rows.append(
                Row(
                    "links",
                    f"{what} β={beta} {label}",
                    ("firmware=fixed", f"beta={beta}", f"mode={mode}"),
                    None,
                )
            )
    return rows


def time_controller(
    kind: ControllerKind, inputs: list[tuple[Measurement, Reference]], repeats: int = 3
) -> float:
    """Best-of-``repeats`` wall time [s] of the controller alone over recorded inputs.

    The plant is not in the loop: the measurements and references of a closed-loop run are
    fed to a fresh controller, as the paper times its controller (its MATLAB figure).
    """
    best = float("inf")
    for _ in range(repeats):
        fw = FloatFirmware(ControllerParams(kind=kind))
        t0 = time.perf_counter()
        for meas, ref in inputs:
            fw.tick(meas, ref)
        best = min(best, time.perf_counter() - t0)
    return best


def recorded_inputs(result: RunResult) -> list[tuple[Measurement, Reference]]:
    """(measurement, reference) per tick rebuilt from a run's time series (ideal sensors)."""
    planner = assembly.make_planner(result.scenario)
    ts = result.series
    cols = [ts.col(c) for c in ("x", "y", "z", "theta", "u", "r", "w")]
    out = []
    for k in range(ts.rows):
        t_us = k * 20_000
        x, y, z, th, u, r, w = (float(c[k]) for c in cols)
        yaw = math.remainder(th, 2.0 * math.pi)
        out.append((Measurement(t_us, x, y, z, yaw, u, r, w), planner.reference(t_us)))
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Output directory."""
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("runs/reproduce"),
        help="output directory (default: runs/reproduce)",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--no-links",
        action="store_true",
        help="skip the firmware-in-the-loop rows over the default links",
    )


def _fmt(v: float | None, digits: int = 3) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def _link_differences(rows: list[Row]) -> list[str]:
    """Relative difference of the settled RMS, FIL over the default links vs in-process."""
    out = ["| pair | Δe_x | Δe_y | Δe_z | Δe_θ |", "|---|---|---|---|---|"]
    for a, b in zip(rows[::2], rows[1::2], strict=True):
        assert a.result is not None and b.result is not None
        ra, rb = a.result.summary.rms_settled, b.result.summary.rms_settled
        cells = " | ".join(f"{100 * (rb[k] / ra[k] - 1):+.0f} %" if ra[k] else "—" for k in AXES)
        out.append(f"| {b.label} vs in-process | {cells} |")
    out += [
        "",
        "Over the default links the Jetson sends the position fix first (45 B, 4.1 ms at "
        "115200 baud with its latency) and the STM32 ticks 5 ms after the sensor instant "
        "(`link.stm32_phase_us`), so the law uses every input of t_k at tick k, as in "
        "process; the IMU and depth frames arrive 0.2-0.3 ms after their sample. What is "
        "left is the 6 ms actuation delay (the PWM acts from the actuator node's 2 ms update "
        "after t_k + 5.9 ms). With the former 1 ms phase and the reference first, the fix "
        "was 21 ms old and the settled x, y and θ errors on the spiral 4-13× these.",
        "",
    ]
    return out


def _running_time_note(timing: dict[str, Any]) -> str:
    ours = timing["with_tds_s"] / timing["without_tds_s"]
    paper = PAPER_RUNNING_TIME_S["with_tds"] / PAPER_RUNNING_TIME_S["without_tds"]
    cheaper = "cheaper" if ours < 1.0 else "dearer"
    return (
        f"Python times vary with the machine: compare ratios. With/without TDs is {ours:.2f} "
        f"here (the TD variant is {cheaper}) and {paper:.2f} in the paper. Here the variant "
        "without TDs evaluates the hand-written analytic Eq. 26 and one backward difference, "
        "where the TDs cost four fhan evaluations a tick; the paper's saving comes from "
        "avoiding the differentiation of Eq. 24 it would otherwise have to carry out."
    )


def render_report(rows: list[Row], td: dict[str, Any], timing: dict[str, Any]) -> str:
    """report.md: our numbers beside the paper's."""
    lines = [
        "# The paper's experiments, reproduced",
        "",
        "Generated by `tasr-fil reproduce`. RMS of the body-frame errors x_e, y_e, z_e [m] and",
        "θ_e [rad] (SPEC §3). *whole* = the whole run from t = 0 (start-up transient included);",
        "*settled* = t ≥ 20 s. Spiral runs are 100 s (Eq. 47), raster runs 220 s (Eq. 49).",
        "The paper's a1..c2 are not recoverable, so absolute numbers differ from its tables;",
        "what must hold is the shape: TDs-LESO-BSC insensitive to β, and far better than BSC",
        "at β = 5, above all in heave. Ideal actuators unless a row says otherwise.",
        "",
    ]
    titles = {
        "table2": "Table 2: spiral, TDs-LESO-BSC, β ∈ {1, 3, 5}",
        "table3": "Table 3: spiral, β = 5, TDs-LESO-BSC against BSC",
        "table4": "Table 4: raster scan, β = 5, TDs-LESO-BSC against BSC",
        "table3_fixed": "Table 3 with the fixed-point STM32 firmware",
        "table4_fixed": "Table 4 with the fixed-point STM32 firmware",
        "table3_full": "Table 3 with the fixed-point firmware and the full actuator chain "
        "(allocation → PWM → jets and servos)",
        "table4_full": "Table 4 with the fixed-point firmware and the full actuator chain",
        "full_chain_experiments": "The full actuator chain at β = 5: demand against capacity, "
        "before and after the reversal hold",
        "links": "The fixed-point firmware in the loop over the default links (115200 baud "
        "UART, 1 Mbit/s CAN, their latencies) against the in-process binding",
    }
    for table in dict.fromkeys(r.table for r in rows):
        lines += [f"## {titles.get(table, table)}", ""]
        if table == "full_chain_experiments":
            lines += _full_chain_section(rows)
            continue
        lines.append("| run | window | e_x | e_y | e_z | e_θ | paper e_x | e_y | e_z | e_θ |")
        lines.append("|---|---|---|---|---|---|---|---|---|---|")
        for row in (r for r in rows if r.table == table):
            assert row.result is not None
            s = row.result.summary
            paper = PAPER.get(row.paper_key or "")
            for window, rms in (("whole", s.rms), ("settled", s.rms_settled)):
                ours = " | ".join(_fmt(rms[a], 4) for a in AXES)
                theirs = " | ".join(_fmt(paper[a]) for a in AXES) if paper else "— | — | — | —"
                lines.append(f"| {row.label} | {window} | {ours} | {theirs} |")
        lines.append("")
        alloc = [
            (r.label, r.result.summary.allocation)
            for r in rows
            if r.table == table and r.result is not None and r.result.summary.allocation
        ]
        for label, a in alloc:
            lines.append(
                f"- {label}: the allocation could not achieve the command in "
                f"{100 * a['fraction_reduced']:.1f} % of the ticks (surge reduced "
                f"{a['surge_reduced']}×, heave {a['heave_reduced']}×, yaw {a['yaw_reduced']}×)"
            )
        if alloc:
            lines += [
                "",
                "Four ±0.95 N jets tilted at most π/6 cannot deliver the paper's ±4 N box: "
                "1.9 N of heave at most, and about 1 N while surging at 1.5 N. Under β = 5 "
                "surge and heave together ask for more than that: the allocation gives heave "
                "first and surge loses (the paper's own 'limited thrust capability', here "
                "counted); demand against capacity is in the full-chain section below.",
                "",
            ]
        if table == "links":
            lines += _link_differences([r for r in rows if r.table == "links"])
    lines += [
        "## TD derivative tracking (Sec. 4.1), spiral β = 1, settled",
        "",
        "| signal | ours (RMS of TD v2 − d/dt, central difference) | paper |",
        "|---|---|---|",
        f"| u̇_d [m/s²] | {td['u_d']:.2e} | {PAPER_TD_RMS['u_d']:.1e} |",
        f"| ṙ_d [rad/s²] | {td['r_d']:.2e} | {PAPER_TD_RMS['r_d']:.1e} |",
        "",
        "## Controller running time, 100 s spiral (5,000 ticks), controller alone",
        "",
        "| variant | ours [s] | paper (MATLAB) [s] |",
        "|---|---|---|",
        f"| with TDs (TDs-LESO-BSC) | {timing['with_tds_s']:.3f} | "
        f"{PAPER_RUNNING_TIME_S['with_tds']:.3f} |",
        f"| without TDs (Eq. 26 + backward difference) | {timing['without_tds_s']:.3f} | "
        f"{PAPER_RUNNING_TIME_S['without_tds']:.3f} |",
        f"| whole closed loop, plant included, TDs-LESO-BSC | {timing['closed_loop_s']:.3f} | — |",
        "",
        _running_time_note(timing),
        "",
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run every row, write report.md, tables.json and the figures."""
    out = prepare_dir(args.out)
    rows = base_rows() + fixed_point_rows() + full_chain_rows() + full_chain_experiment_rows()
    for extra in EXTRA_ROWS:
        rows.extend(extra())
    if not args.no_links:
        rows.extend(link_rows())
    for row in rows:
        print(f"running {row.table}: {row.label} ({', '.join(row.overrides)})")
        row.result = run_row(row)
    spiral1 = next(r for r in rows if r.paper_key == "table2_beta1").result
    assert spiral1 is not None
    td = spiral1.summary.td_rms_settled
    inputs = recorded_inputs(spiral1)
    timing = {
        "ticks": len(inputs),
        "with_tds_s": time_controller(ControllerKind.TDS_LESO_BSC, inputs),
        "without_tds_s": time_controller(ControllerKind.LESO_BSC, inputs),
        "closed_loop_s": spiral1.wall_s,
        "paper": PAPER_RUNNING_TIME_S,
    }
    tables: dict[str, Any] = {}
    for row in rows:
        tables.setdefault(row.table, []).append(row.to_json())
    demand = _full_chain_demand(rows)
    if demand is not None:
        tables["full_chain_demand"] = full_chain.disturbance_against_capacity(
            demand["after"], SETTLE_S
        )
    tables["td_rms_settled"] = {**td, "paper": PAPER_TD_RMS}
    tables["running_time"] = timing
    write_json(out / "tables.json", tables)
    (out / "report.md").write_text(render_report(rows, td, timing), encoding="utf-8")
    if not args.no_figures:
        _comparison_figures(rows, out)
        if demand is not None:
            from hil_bridge import figures  # noqa: PLC0415  # matplotlib only when drawing

            figures.demand_capacity(
                demand,
                out / "fig_full_chain_demand.png",
                "spiral: tds-leso-bsc, fixed firmware, full actuators, inprocess, β = 5",
            )
    print(f"wrote {out}/report.md, {out}/tables.json")
    return 0


SETTLE_S = 20.0  # [s] the settled window of the report (t ≥ 20 s)
SPIRAL_TDS_FULL = "spiral β=5 tds-leso-bsc full chain"


def _full_chain_pair(rows: list[Row]) -> tuple[Row, Row] | None:
    """The spiral β = 5 TDs-LESO-BSC full-chain rows before and after the reversal hold."""
    after = [r for r in rows if r.table == "table3_full" and r.label == SPIRAL_TDS_FULL]
    before = [
        r for r in rows
        if r.table == "full_chain_experiments" and r.label == SPIRAL_TDS_FULL
        and r.variant == full_chain.BEFORE
    ]  # fmt: skip
    return (before[0], after[0]) if before and after else None


def _full_chain_demand(rows: list[Row]) -> dict[str, dict[str, Any]] | None:
    """Demand against capacity per tick of the spiral pair (figure and tables.json)."""
    pair = _full_chain_pair(rows)
    if pair is None:
        return None
    out = {}
    for name, row in zip(("before", "after"), pair, strict=True):
        assert row.result is not None and isinstance(row.firmware, FixedControlChain)
        out[name] = full_chain.demand_series(row.result, row.firmware)
    return out


def _full_chain_section(rows: list[Row]) -> list[str]:
    """report.md's full-chain section: the runs side by side and what they show."""
    full = [r for r in rows if r.result is not None and r.law is not None]
    rank = {full_chain.BEFORE: 0, full_chain.AS_BUILT: 1}  # then the experiments
    order = sorted(
        full, key=lambda r: ("raster" in r.label, "bsc full" in r.label, rank.get(r.variant, 2))
    )  # spiral before raster, TDs-LESO-BSC before BSC
    entries = [full_chain.Entry(r.label, r.variant, r.result) for r in order if r.result]
    lines = [
        "Fixed-point firmware, full chain, ideal sensors. *over capacity*: ticks whose "
        "bounded command exceeds what the allocation can give on that axis; *short*: "
        "|bounded| − |achieved|, mean over the run. A branch change reverses two jets.",
        "",
        *full_chain.comparison_table(entries),
        "",
    ]
    pair = _full_chain_pair(rows)
    demand = _full_chain_demand(rows)
    if pair is not None and demand is not None:
        before, after = pair
        assert before.result is not None and after.result is not None
        dist = full_chain.disturbance_against_capacity(demand["after"], SETTLE_S)
        lines += full_chain.explanation(dist, before.result, after.result)
        lines += [
            "",
            "`fig_full_chain_demand.png`: per axis, the bounded command, the achieved τ, the "
            "force tracking takes against the disturbance −f(v_ref)/b and the capacity, "
            "before and after.",
            "",
        ]
    return lines


def _comparison_figures(rows: list[Row], out: Path) -> None:
    from hil_bridge import figures  # noqa: PLC0415  # matplotlib only when drawing

    def series(row: Row) -> dict[str, Any]:
        assert row.result is not None
        ts = row.result.series
        return {name: ts.col(name) for name in ts.index}

    for table, fig_no, what in (("table3", 15, "spiral"), ("table4", 17, "raster")):
        chosen = [r for r in rows if r.table == table]
        runs = {r.label: series(r) for r in chosen}
        how = "float golden model, ideal actuators, inprocess, β = 5"
        figures.trajectory_3d(
            runs, out / f"fig{fig_no}_{what}_trajectories.png", f"Fig. {fig_no}: {what}, {how}"
        )
        figures.errors(
            runs,
            out / f"fig{fig_no + 1}_{what}_errors.png",
            f"Fig. {fig_no + 1}: {what} errors, {how}",
            settle_s=SETTLE_S,
        )
    spiral = next(r for r in rows if r.paper_key == "table2_beta1")
    title = "spiral: tds-leso-bsc, float golden model, ideal actuators, inprocess, β = 1"
    figures.run_figures(series(spiral), out, title, CONTROL_PERIOD_S, settle_s=SETTLE_S)
