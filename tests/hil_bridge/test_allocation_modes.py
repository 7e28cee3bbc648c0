"""summary.json's ``allocation`` section and the per-tick demand in every mode.

The section is built by one function (:func:`hil_bridge.full_chain.allocation_section`) from
the laws a :class:`~hil_bridge.full_chain.LawLog` saw the firmware start: in process, in
lockstep and in real time it has the same keys, and with ideal links lockstep's values
are the in-process loop's; several laws (the firmware re-entered TRACKING) merge into the
section their ticks together give.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from firmware_py.stm32.chain import CAPACITY_TIE, FixedControlChain
from hil_bridge import config, full_chain
from hil_bridge.cli import main
from hil_bridge.errors import BridgeError
from hil_bridge.modes import inprocess, lockstep, realtime
from hil_bridge.summary import RunResult

pytestmark = pytest.mark.slow  # full-chain runs in every mode

# 30 s of the spiral at β = 5, ideal links: surge over capacity and the reversal hold at work
FULL = ("actuators=full", "beta=5", "duration_s=30", "link.ideal=true", "output.mcap=false")


def _keys(obj: Any, prefix: str = "") -> set[str]:
    if not isinstance(obj, dict):
        return set()
    out = set()
    for k, v in obj.items():
        out.add(prefix + k)
        out |= _keys(v, f"{prefix}{k}.")
    return out


@cache
def _pair() -> tuple[RunResult, lockstep.LockstepResult]:
    cfg = config.load("spiral").with_overrides(FULL)
    return inprocess.run(cfg), lockstep.run(cfg.with_overrides(("mode=lockstep",)))


def test_lockstep_writes_the_in_process_allocation_section() -> None:
    ip, ls = _pair()
    a, b = ip.summary.allocation, ls.run.summary.allocation
    assert a is not None and b is not None
    assert _keys(a) == _keys(b) and "demand_vs_capacity.w.over_capacity_fraction" in _keys(a)
    assert a["surge_reduced"] > 100 and a["branch_changes"] > 0  # the run exercises them
    ticks = ls.run.summary.ticks
    for key in ("ticks_reduced", "surge_reduced", "heave_reduced", "branch_changes"):
        assert abs(a[key] - b[key]) <= max(2, 0.01 * ticks), key
    assert b["reversal_hold_ticks"] == pytest.approx(a["reversal_hold_ticks"], abs=5)
    assert b["fraction_reduced"] == pytest.approx(a["fraction_reduced"], abs=0.01)
    for ch in ("u", "w", "r"):
        da, db = a["demand_vs_capacity"][ch], b["demand_vs_capacity"][ch]
        for key in ("peak_bounded", "peak_achieved", "capacity_mean"):
            assert db[key] == pytest.approx(da[key], rel=0.02), (ch, key)
        for key in ("over_capacity_fraction", "shortfall_mean"):
            assert db[key] == pytest.approx(da[key], abs=0.01), (ch, key)


def test_lockstep_demand_lines_up_with_its_ticks() -> None:
    ip, ls = _pair()
    assert ip.demand is not None and ls.run.demand is not None
    assert set(ls.run.demand) == set(ip.demand)
    n = ls.run.series.rows
    assert all(v.shape == (n,) for v in ls.run.demand.values())
    ran = np.array([r.result is not None for r in ls.rig.reports])
    assert np.all(np.isfinite(ls.run.demand["cap_w"][ran]))
    assert np.all(np.isnan(ls.run.demand["cap_w"][~ran]))
    # the bounded heave the allocation was asked for is the τw the time series records
    tau_w = ls.run.series.col("tau_w")
    assert np.allclose(ls.run.demand["tau_w"][ran], tau_w[ran], atol=1e-6)
    # and the two modes see the same capacity, tick for tick, to the allocation's LSBs
    assert np.nanmax(np.abs(ls.run.demand["cap_w"] - ip.demand["cap_w"])) < 0.05


def test_ideal_actuators_have_no_allocation_section() -> None:
    cfg = config.load("spiral").with_overrides(("duration_s=2", "output.mcap=false"))
    res = lockstep.run(cfg)
    assert res.run.summary.allocation is None and res.run.demand is None
    assert "allocation" not in res.run.summary.as_dict()


def _chain_run(seconds: float) -> tuple[FixedControlChain, int]:
    cfg = config.load("spiral").with_overrides(
        ("actuators=full", "beta=5", f"duration_s={seconds}", "mode=inprocess")
    )
    law = full_chain.chain_law()(cfg)
    assert isinstance(law, FixedControlChain)
    return law, inprocess.run(cfg, law=law).series.rows


def test_several_laws_merge_into_the_section_of_their_ticks_together() -> None:
    (a, na), (b, nb) = _chain_run(3.0), _chain_run(5.0)
    merged = full_chain.allocation_section([a, b], na + nb)
    assert merged is not None
    ra: dict[str, Any] = a.allocation_report(na)
    rb: dict[str, Any] = b.allocation_report(nb)
    for key in ("ticks_reduced", "surge_reduced", "branch_changes", "reversal_hold_ticks"):
        assert merged[key] == ra[key] + rb[key], key
    assert merged["fraction_reduced"] == merged["ticks_reduced"] / (na + nb)
    # the per-axis entries against a plain computation over every sample of both laws
    samples = [*(a.capacity_trace or []), *(b.capacity_trace or [])]
    assert len(samples) == na + nb
    for ch, name in (("u", "tau_u"), ("w", "tau_w"), ("r", "tau_r")):
        bounded = np.array([abs(getattr(s.bounded, name)) for s in samples])
        got = np.array([abs(getattr(s.achieved, name)) for s in samples])
        cap = np.array([getattr(s.capacity, name) for s in samples])
        cmd = np.array([abs(getattr(s.command, name)) for s in samples])
        d = merged["demand_vs_capacity"][ch]
        assert d["peak_command"] == pytest.approx(cmd.max())
        assert d["peak_bounded"] == pytest.approx(bounded.max())
        assert d["capacity_min"] == pytest.approx(cap.min())
        assert d["capacity_mean"] == pytest.approx(cap.mean())
        assert d["over_capacity_fraction"] == pytest.approx(np.mean(bounded > cap + CAPACITY_TIE))
        assert d["shortfall_mean"] == pytest.approx(np.mean(np.maximum(bounded - got, 0.0)))


def test_capacity_rows_put_each_law_on_the_ticks_it_ran() -> None:
    (a, na), (b, nb) = _chain_run(1.0), _chain_run(1.0)
    ran = [False] * 3 + [True] * na + [False] * 2 + [True] * nb
    rows = full_chain.capacity_rows([a, b], ran)
    assert rows is not None and rows.shape == (len(ran), len(full_chain.CAPACITY_COLUMNS))
    assert np.all(np.isnan(rows[:3])) and np.all(np.isnan(rows[3 + na : 5 + na]))
    first = a.capacity_trace[0] if a.capacity_trace else None
    assert first is not None and rows[3, 7] == first.capacity.tau_w
    with pytest.raises(BridgeError, match="capacity samples for"):
        full_chain.capacity_rows([a, b], ran[:-1])
    assert full_chain.capacity_rows([object()], ran) is None  # no full chain, no rows
    with pytest.raises(BridgeError, match="record_capacity"):
        full_chain.capacity_rows([FixedControlChain()], [])


def test_a_lockstep_full_chain_run_draws_demand_against_capacity(tmp_path: Path) -> None:
    argv = ["run", "spiral", "--out", str(tmp_path), "--quiet", "--set", "duration_s=3"]
    argv += ["--set", "actuators=full", "--set", "output.mcap=false"]
    assert main(argv) == 0
    assert (tmp_path / "fig_demand_capacity.png").stat().st_size > 10_000


@pytest.mark.realtime
@pytest.mark.slow
def test_realtime_writes_the_same_allocation_keys(tmp_path: Path) -> None:
    cfg = config.load("spiral").with_overrides(
        ("mode=realtime", "actuators=full", "duration_s=3", "output.mcap=false")
    )
    rt = realtime.run(cfg, None, tmp_path)
    ls = lockstep.run(cfg.with_overrides(("mode=lockstep",)))
    a, b = rt.run.summary.allocation, ls.run.summary.allocation
    assert a is not None and b is not None and _keys(a) == _keys(b)
    demand = rt.run.demand
    assert demand is not None and demand["cap_w"].shape == (rt.run.series.rows,)
    assert np.isfinite(demand["cap_w"]).sum() > 0.5 * rt.run.series.rows
