"""Per-tick |τ_fixed − τ_float| within the bound derived from the Q formats.

Re-synchronised comparison over recorded closed-loop runs: at every checked tick the
float golden model's state is quantized to the fixed-point state, and both
implementations run one control step from that same state with the same inputs (the
float model gets the exact real values the integers stand for). The difference is then
the fixed-point arithmetic alone, which :class:`ErrorModel` bounds. The LESO update of the
tick is checked the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from firmware_py.reference.controller import ControllerState, control_step, observer_step
from firmware_py.reference.leso import leso_step
from firmware_py.reference.params import ControllerKind, ControllerParams
from firmware_py.signals import Measurement, Reference
from firmware_py.stm32.binding import (
    ErrorModel,
    measurement_from_q,
    measurement_q,
    reference_from_q,
    reference_q,
    state_from_q,
    state_q,
    wrench_from_q,
)
from firmware_py.stm32.control_q import control_step_q, observer_step_q
from firmware_py.stm32.qformats import Sat
from hil_bridge import config
from hil_bridge.commands import reproduce
from hil_bridge.modes import inprocess

pytestmark = pytest.mark.slow  # the paper's whole runs against the derived error bound


def recorded(name: str, kind: str, duration_s: float) -> list[tuple[Measurement, Reference]]:
    """Inputs of a float closed-loop run at β = 5 (ideal sensors)."""
    scn = config.load(name).with_overrides(
        ["beta=5", f"controller={kind}", f"duration_s={duration_s}", "output.figures=false"]
    )
    return reproduce.recorded_inputs(inprocess.run(scn))


@dataclass
class Worst:
    """Largest |Δ| / bound seen per signal."""

    ratio: dict[str, float] = field(default_factory=dict)

    def check(self, name: str, diff: float, bound: float, tick: int) -> None:
        assert diff <= bound, f"tick {tick}: |Δ{name}| = {diff:.3e} > bound {bound:.3e}"
        self.ratio[name] = max(self.ratio.get(name, 0.0), diff / bound)


def resync(inputs: list[tuple[Measurement, Reference]], kind: ControllerKind, every: int) -> Worst:
    p = ControllerParams(kind=kind)
    model = ErrorModel(p)
    pq = model.q
    worst = Worst()
    s = ControllerState()
    channels = (("surge", "leso_u", p.leso_u), ("yaw", "leso_r", p.leso_r))
    channels += (("heave", "leso_w", p.leso_w),)
    for k, (m, r) in enumerate(inputs):
        if k % every == 0:
            sq = state_q(s)
            sd = state_from_q(sq, s.s)
            mq, rq = measurement_q(m), reference_q(r)
            md, rd = measurement_from_q(mq), reference_from_q(rq)
            after_q, oq = control_step_q(pq, sq, mq, rq)
            _, of = control_step(p, sd, md, rd)
            bound = model.tau_bound(sd, md, rd)
            fx = wrench_from_q(oq.tau_u, oq.tau_w, oq.tau_r)
            worst.check("tau_u", abs(fx.tau_u - of.tau_u), bound.tau_u, k)
            worst.check("tau_w", abs(fx.tau_w - of.tau_w), bound.tau_w, k)
            worst.check("tau_r", abs(fx.tau_r - of.tau_r), bound.tau_r, k)
            assert _tau_only(after_q.sat, sq.sat), f"tick {k}: a Q format clamped"
            if kind is not ControllerKind.BSC:
                # the LESO step of this tick from the fixed state, against the float one
                nxt = observer_step_q(pq, after_q, (oq.tau_u, oq.tau_w, oq.tau_r))
                ad = state_from_q(after_q, s.s)
                nd = state_from_q(nxt, s.s)
                ys = (ad.s, ad.theta, ad.z)
                taus = (fx.tau_u, fx.tau_r, fx.tau_w)
                for (name, attr, ch), y, tau in zip(channels, ys, taus, strict=True):
                    before, got = getattr(ad, attr), getattr(nd, attr)
                    want = leso_step(ch, before, y, tau, wrap=name == "yaw")
                    b = model.leso_bound(name, before, y, tau)
                    worst.check(f"{name}.z1", abs(got.z1 - want.z1), b[0], k)
                    worst.check(f"{name}.z2", abs(got.z2 - want.z2), b[1], k)
                    worst.check(f"{name}.z3", abs(got.z3 - want.z3), b[2], k)
        s, out = control_step(p, s, m, r)
        s = observer_step(p, s, out.tau)
    return worst


def _tau_only(after: tuple[int, ...], before: tuple[int, ...]) -> bool:
    """Only the actuator-bound counters moved (no int32 format clamped)."""
    changed = {i for i, (a, b) in enumerate(zip(after, before, strict=True)) if a != b}
    return changed <= {Sat.TAU_U, Sat.TAU_W, Sat.TAU_R}


CASES = [
    ("spiral", "tds-leso-bsc", 100.0, 2),
    ("raster", "tds-leso-bsc", 130.0, 3),  # start-up, two corners
    ("spiral", "bsc", 60.0, 2),
    ("raster", "bsc", 70.0, 3),
    ("raster", "leso-bsc", 70.0, 3),
]


@pytest.mark.parametrize(("name", "kind", "duration", "every"), CASES)
def test_tau_error_stays_within_the_derived_bound(
    name: str, kind: str, duration: float, every: int
) -> None:
    worst = resync(recorded(name, kind, duration), ControllerKind(kind), every)
    # the bound holds on every tick (checked inside) and is not vacuous: the worst tick
    # uses a sizeable part of it
    assert max(worst.ratio[c] for c in ("tau_u", "tau_w", "tau_r")) > 0.2
