"""The full fixed-point chain in the closed loop: control law → allocation → PWM → plant."""

from __future__ import annotations

from functools import cache

import pytest

from firmware_py.signals import Measurement, Reference
from firmware_py.stm32.allocation import AllocParams, allocate
from firmware_py.stm32.chain import FixedControlChain, LesoInput
from hil_bridge import assembly, config
from hil_bridge.modes import inprocess
from hil_bridge.summary import RunResult

pytestmark = pytest.mark.slow  # whole spirals through the full actuator chain


@cache
def _run(*overrides: str) -> RunResult:
    return inprocess.run(
        config.load("spiral").with_overrides(
            ("firmware=fixed", "actuators=full", "output.figures=false", *overrides)
        )
    )


def test_spiral_beta1_tracks_through_the_full_actuator_chain() -> None:
    rms = _run("beta=1").summary.as_dict()["rms_settled"]
    for axis in ("x", "y", "z"):
        assert rms[axis] <= 0.05, axis
    assert rms["theta"] <= 0.05


def test_allocation_saturation_is_counted_and_reported() -> None:
    quiet = _run("beta=1").summary.as_dict()["allocation"]
    heavy = _run("beta=5").summary.as_dict()["allocation"]
    assert 0.0 <= quiet["fraction_reduced"] < heavy["fraction_reduced"] <= 1.0
    assert heavy["heave_reduced"] > 0  # heave while surging is what the jets cannot give


def test_chain_outputs_pwm_and_feeds_the_achieved_tau_back() -> None:
    chain = FixedControlChain()
    ref = Reference(
        0, 0.0, 0.0, -1.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0
    )
    res = chain.tick(Measurement(0, 0.0, 0.0, 0.0, 0.0), ref)
    assert res.pulses_us is not None and len(res.pulses_us) == 18
    assert all(isinstance(p, int) for p in res.pulses_us)
    assert all(1100 <= p <= 1900 for p in res.pulses_us[:4])
    # 1 m above the reference: the achieved τ is the float golden allocation's, to 1e-4
    o = res.control
    golden = allocate(o.tau_u, o.tau_w, o.tau_r).achieved
    assert res.applied.tau_u == pytest.approx(golden.tau_u, abs=1e-4)
    assert res.applied.tau_w == pytest.approx(golden.tau_w, abs=1e-4)
    assert res.applied.tau_r == pytest.approx(golden.tau_r, abs=1e-6)
    assert res.applied.tau_w < 0.0


def test_allocation_report_has_demand_against_capacity() -> None:
    a = _run("beta=5").summary.as_dict()["allocation"]
    dvc = a["demand_vs_capacity"]
    for ch in ("u", "w", "r"):
        d = dvc[ch]
        assert d["peak_command"] >= d["peak_bounded"] >= 0.0
        assert 0.0 <= d["capacity_min"] <= d["capacity_mean"] + 1e-9
        assert 0.0 <= d["over_capacity_fraction"] <= 1.0
        assert 0.0 <= d["shortfall_mean"] <= d["shortfall_max"]
    assert dvc["w"]["capacity_mean"] <= 1.9 + 1e-9  # four jets at 30°: 4 Fm sin(π/6)
    assert dvc["w"]["peak_achieved"] <= 1.9 + 1e-6
    assert dvc["w"]["over_capacity_fraction"] > 0.05  # β = 5 asks more heave than exists
    assert dvc["r"]["over_capacity_fraction"] == 0.0  # yaw always fits
    assert a["branch_changes"] >= 0 and a["reversal_hold_ticks"] > 0


def test_reversal_hold_keeps_depth_through_the_spiral_s_disturbance_peak() -> None:
    # 60 s covers the β = 5 disturbance peak (t = 37.5 s); settled window 20-60 s. The
    # memoryless allocation with its 0.05 N slack (before the hold) reversed jets every
    # tick or two there and lost 1.5 m of depth.
    cfg = config.load("spiral").with_overrides(
        ("firmware=fixed", "actuators=full", "beta=5", "duration_s=60", "output.figures=false")
    )
    params = assembly.make_controller_params(cfg)
    held = inprocess.run(cfg, law=FixedControlChain(params))
    before = AllocParams(heave_slack_n=0.05, reversal_hold_ticks=0)
    memoryless = inprocess.run(cfg, law=FixedControlChain(params, before))
    z_held, z_free = held.summary.rms_settled["z"], memoryless.summary.rms_settled["z"]
    assert z_held < 0.5 and 3.0 * z_held < z_free
    changes_held = held.summary.allocation["branch_changes"]  # type: ignore[index]
    changes_free = memoryless.summary.allocation["branch_changes"]  # type: ignore[index]
    assert 2 * changes_held < changes_free


def test_leso_can_be_fed_the_command_for_the_controlled_experiment() -> None:
    ref = Reference(
        0, 0.0, 0.0, -1.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0
    )
    meas = Measurement(0, 0.0, 0.0, 0.0, 0.0)
    achieved = FixedControlChain().tick(meas, ref)
    command = FixedControlChain(leso_input=LesoInput.COMMAND).tick(meas, ref)
    assert command.pulses_us == achieved.pulses_us  # the same jets and ankles
    o = command.control
    assert command.applied.tau_u == pytest.approx(o.tau_u, abs=1e-6)  # the bounded command
    assert command.applied.tau_w == pytest.approx(o.tau_w, abs=1e-6)
    assert achieved.applied.tau_u < o.tau_u - 0.1  # surge given up for heave


def test_capacity_trace_has_one_sample_per_tick() -> None:
    chain = FixedControlChain(record_capacity=True)
    assert FixedControlChain().capacity_trace is None
    ref = Reference(
        0, 0.0, 0.0, -1.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0
    )
    for k in range(3):
        chain.tick(Measurement(k * 20_000, 0.0, 0.0, 0.0, 0.0), ref)
    trace = chain.capacity_trace
    assert trace is not None and len(trace) == 3
    s = trace[0]
    assert s.capacity.tau_r == pytest.approx(0.475)
    assert abs(s.achieved.tau_w) <= s.capacity.tau_w + 1e-6
    assert abs(s.bounded.tau_w) <= abs(s.command.tau_w) + 1e-9
