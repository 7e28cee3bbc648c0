"""The full fixed-point chain in the closed loop: control law → allocation → PWM → plant."""

from __future__ import annotations

from functools import cache

import pytest

from firmware_py.signals import Measurement, Reference
from firmware_py.stm32.allocation import allocate
from firmware_py.stm32.chain import FixedControlChain
from hil_bridge import config
from hil_bridge.modes import inprocess
from hil_bridge.summary import RunResult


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
