"""Demand against the full chain's capacity, as reproduce reports it (hil_bridge.full_chain)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from firmware_py.stm32.chain import FixedControlChain
from hil_bridge import config, figures, full_chain
from hil_bridge.commands import reproduce
from hil_bridge.commands.reproduce import IDEAL_SENSORS
from hil_bridge.errors import BridgeError
from hil_bridge.modes import inprocess
from hil_bridge.summary import RunResult


@cache
def _run() -> tuple[RunResult, FixedControlChain]:
    # 45 s of the spiral at β = 5: through the disturbance peak at t = 37.5 s
    cfg = config.load("spiral").with_overrides(
        ("firmware=fixed", "actuators=full", "beta=5", "duration_s=45", "output.figures=false")
    )
    law = full_chain.chain_law()(cfg)
    assert isinstance(law, FixedControlChain)
    return inprocess.run(cfg, law=law), law


def test_demand_series_lines_up_with_the_run() -> None:
    result, chain = _run()
    d = full_chain.demand_series(result, chain)
    assert set(d) == {"t_s"} | {f"{k}_{c}" for c in "uwr" for k in ("tau", "cap", "dist")} | {
        f"tau_{c}_alloc" for c in "uwr"
    }
    n = result.series.rows
    assert all(len(v) == n for v in d.values())
    assert np.all(np.abs(d["tau_w_alloc"]) <= d["cap_w"] + 1e-6)
    # the force that holds heave against Eq. 48 peaks near 1.9 N, as the capacity does
    assert 1.7 < float(np.max(np.abs(d["dist_w"]))) < 2.1
    assert float(np.max(d["cap_w"])) == pytest.approx(1.9, abs=0.01)


def test_disturbance_against_capacity_says_surge_must_give_way() -> None:
    result, chain = _run()
    dist = full_chain.disturbance_against_capacity(
        full_chain.demand_series(result, chain), settle_s=20.0
    )
    w, u = dist["w"], dist["u"]
    assert 30.0 < w["t_peak_s"] < 45.0
    assert w["peak_n"] == pytest.approx(w["capacity_at_peak_n"], abs=0.05)  # no reserve
    assert u["peak_n"] > 1.0  # the surge the same disturbance asks for
    pk = dist["at_heave_peak"]
    assert pk["t_s"] == pytest.approx(37.5, abs=1.0) and pk["surge_n"] > 1.0
    assert pk["heave_capacity_with_surge_n"] < pk["heave_n"] - 0.5  # not both at once
    assert dist["joint_beyond_fraction"] > 0.3  # the two together do not fit
    assert dist["heave_alone_fraction"] > 0.5  # but heave alone mostly does


def test_demand_series_needs_the_recording_chain(tmp_path: Path) -> None:
    result, _ = _run()
    with pytest.raises(BridgeError, match="record_capacity"):
        full_chain.demand_series(result, FixedControlChain())
    d = full_chain.demand_series(*_run())
    path = figures.demand_capacity({"a": d, "b": d}, tmp_path / "fig.png", "spiral")
    assert path.stat().st_size > 10_000


def test_reproduce_reports_the_full_chain_before_and_after() -> None:
    # two 40 s rows stand in for reproduce's 100 s ones (the section only needs the pair)
    full = ("firmware=fixed", "actuators=full", "beta=5", "duration_s=40", *IDEAL_SENSORS)
    after = reproduce.Row(
        "table3_full", reproduce.SPIRAL_TDS_FULL, full, "table3_tds-leso-bsc",
        law=full_chain.chain_law(),
    )  # fmt: skip
    before = reproduce.Row(
        "full_chain_experiments", reproduce.SPIRAL_TDS_FULL, full, None,
        law=full_chain.chain_law(full_chain.MEMORYLESS_ALLOCATION), variant=full_chain.BEFORE,
    )  # fmt: skip
    for row in (after, before):
        row.result = reproduce.run_row(row)
    timing = {"with_tds_s": 1.0, "without_tds_s": 1.0, "closed_loop_s": 1.0}
    text = reproduce.render_report([after, before], {"u_d": 0.0, "r_d": 0.0}, timing)
    assert "## The full actuator chain at β = 5" in text
    assert "Physics." in text and "Defect (fixed)." in text
    section = text.split("## The full actuator chain at β = 5")[1]
    assert section.index(full_chain.BEFORE) < section.index(full_chain.AS_BUILT)
    assert before.to_json()["variant"] == full_chain.BEFORE
    assert "demand_vs_capacity" in after.to_json()["allocation"]
    assert before.result is not None and after.result is not None
    z_before = before.result.summary.rms_settled["z"]
    assert after.result.summary.rms_settled["z"] * 3 < z_before  # the fix, in 40 s
