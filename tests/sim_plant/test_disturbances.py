"""Disturbances: Eq. 48 values, Gauss–Markov statistics and determinism, currents, sums."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_plant.disturbances import (
    ConstantCurrent,
    Eq48Disturbance,
    GaussMarkov,
    NoDisturbance,
    Sum,
)
from sim_plant.dynamics import ZERO_FORCING, PlantState, integrate
from sim_plant.errors import PlantInputError, PlantParameterError
from sim_plant.params import PlantParams


@pytest.mark.parametrize(
    ("t_us", "shape"),
    [
        (0, 0.0),
        (18_750_000, math.sqrt(0.5)),
        (37_500_000, 1.0),
        (75_000_000, 0.0),
        (112_500_000, -1.0),
        (12_500_000, 0.5),
        (162_500_000, 0.5),
    ],
)
def test_eq48_values(t_us: int, shape: float) -> None:
    d = Eq48Disturbance(3.0)
    ou, orr, ow = d.omega(t_us)
    assert ou == pytest.approx(3.0 * shape, abs=1e-12)
    assert orr == pytest.approx(0.3 * shape, abs=1e-12)
    assert ow == pytest.approx(3.0 * shape, abs=1e-12)
    assert d.water_velocity(t_us) == (0.0, 0.0, 0.0)


def test_eq48_forcing_stages() -> None:
    d = Eq48Disturbance(5.0)
    fs = d.forcing(10_000_000, 4000, 3)
    assert len(fs) == 3
    for i, f in enumerate(fs):
        t0 = 10_000_000 + 4000 * i
        assert (f.omega_u0, f.omega_r0, f.omega_w0) == d.omega(t0)
        assert (f.omega_um, f.omega_rm, f.omega_wm) == d.omega(t0 + 2000)
        assert (f.omega_u1, f.omega_r1, f.omega_w1) == d.omega(t0 + 4000)
        assert (f.current_x, f.current_y, f.current_z) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(("h_us", "n"), [(3, 1), (0, 1), (-2, 1), (2000, -1)])
def test_forcing_rejects_bad_substeps(h_us: int, n: int) -> None:
    with pytest.raises(PlantInputError):
        Eq48Disturbance(1.0).forcing(0, h_us, n)


def test_no_disturbance_is_zero() -> None:
    d = NoDisturbance()
    assert d.omega(123) == (0.0, 0.0, 0.0)
    assert d.forcing(0, 2000, 4) == [ZERO_FORCING] * 4


def test_gauss_markov_is_deterministic_for_a_seed() -> None:
    a = GaussMarkov(0.3, 0.5, seed=42)
    b = GaussMarkov(0.3, 0.5, seed=42)
    c = GaussMarkov(0.3, 0.5, seed=43)
    ta = [a.omega(t) for t in range(0, 10_000_000, 20_000)]
    assert ta == [b.omega(t) for t in range(0, 10_000_000, 20_000)]
    assert ta != [c.omega(t) for t in range(0, 10_000_000, 20_000)]


def test_gauss_markov_is_held_between_updates_and_left_limited() -> None:
    d = GaussMarkov(1.0, 0.2, seed=1, update_period_us=20_000)
    assert d.omega(20_000) == d.value(1) and d.omega(39_999) == d.value(1)
    assert d.omega_before(20_000) == d.value(0)
    assert d.omega_before(20_001) == d.value(1)
    assert d.omega_before(0) == d.value(0)
    f = d.forcing(38_000, 2000, 2)
    assert (f[0].omega_u0, f[0].omega_um, f[0].omega_u1) == (d.value(1)[0],) * 3
    assert (f[1].omega_u0, f[1].omega_um, f[1].omega_u1) == (d.value(2)[0],) * 3


def test_gauss_markov_realization_does_not_depend_on_the_substep() -> None:
    grid = range(0, 4_000_000, 20_000)
    fine = GaussMarkov((0.2, 0.05, 0.3), (0.4, 1.0, 2.0), seed=9)
    coarse = GaussMarkov((0.2, 0.05, 0.3), (0.4, 1.0, 2.0), seed=9)
    f_fine = fine.forcing(0, 1000, 4000)  # queried on 1 ms substeps ...
    f_coarse = coarse.forcing(0, 10_000, 400)  # ... and on 10 ms substeps
    assert [fine.omega(t) for t in grid] == [coarse.omega(t) for t in grid]
    assert f_fine[20].omega_u0 == f_coarse[2].omega_u0 == fine.value(1)[0]
    # querying far ahead first, then the past, gives the same values
    late = GaussMarkov((0.2, 0.05, 0.3), (0.4, 1.0, 2.0), seed=9)
    last = late.omega(3_980_000)
    assert [late.omega(t) for t in grid] == [fine.omega(t) for t in grid]
    assert last == fine.omega(3_980_000)


def test_gauss_markov_plant_trajectory_converges_with_the_substep() -> None:
    # the same realization under different substeps: trajectories differ by RK4 error only
    p = PlantParams()
    s0 = PlantState.at_rest(0.0, 0.0, 0.0, 0.0)
    finals = []
    for h_us in (1000, 2000, 4000):
        d = GaussMarkov(0.5, 0.5, seed=3)
        n = 2_000_000 // h_us
        finals.append(
            integrate(p, s0, [(1.0, 0.5, 0.002)] * n, d.forcing(0, h_us, n), h_us * 1e-6).as_array()
        )
    assert np.abs(finals[0] - finals[1]).max() < 1e-8
    assert np.abs(finals[1] - finals[2]).max() < 1e-7
    other = GaussMarkov(0.5, 0.5, seed=4)
    n = 2_000_000 // 2000
    s_other = integrate(p, s0, [(1.0, 0.5, 0.002)] * n, other.forcing(0, 2000, n), 0.002)
    assert np.abs(s_other.as_array() - finals[1]).max() > 1e-3  # the seed matters


def test_gauss_markov_stationary_std_and_correlation() -> None:
    sigma = (0.5, 0.05, 1.5)
    tau_c = (0.5, 0.2, 2.0)  # [s]
    d = GaussMarkov(sigma, tau_c, seed=2024)
    b = np.array([d.value(k) for k in range(200_000)])  # 4000 s of 20 ms updates
    for ch in range(3):
        assert b[:, ch].std() == pytest.approx(sigma[ch], rel=0.05)
        assert abs(b[:, ch].mean()) < 0.1 * sigma[ch]
        rho = np.corrcoef(b[:-1, ch], b[1:, ch])[0, 1]
        assert rho == pytest.approx(math.exp(-0.02 / tau_c[ch]), abs=0.01)
    # the first value is already stationary (b0 = σ n0), not zero
    starts = np.array([GaussMarkov(1.0, 1.0, seed=s).value(0)[0] for s in range(400)])
    assert starts.std() == pytest.approx(1.0, rel=0.12)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"sigma": -0.1, "tau_c_s": 1.0, "seed": 0}, "sigma"),
        ({"sigma": 0.1, "tau_c_s": 0.0, "seed": 0}, "tau_c_s"),
        ({"sigma": (0.1, 0.2), "tau_c_s": 1.0, "seed": 0}, "sigma"),
        ({"sigma": 0.1, "tau_c_s": 1.0, "seed": -1}, "seed"),
        ({"sigma": 0.1, "tau_c_s": 1.0, "seed": 0, "update_period_us": 0}, "update_period_us"),
        ({"sigma": 0.1, "tau_c_s": 1.0, "seed": 1.5}, "seed"),
    ],
)
def test_gauss_markov_rejects_bad_parameters(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(PlantParameterError, match=field):
        GaussMarkov(**kwargs)  # type: ignore[arg-type]


def test_gauss_markov_rejects_negative_time() -> None:
    with pytest.raises(PlantInputError, match="t_us"):
        GaussMarkov(0.1, 1.0, seed=0).omega(-1)


def test_constant_current_shifts_terminal_ground_speed() -> None:
    p = PlantParams()
    h_us, n = 2000, 15_000  # 30 s
    for theta, (vx, vy) in ((0.0, (0.2, 0.0)), (math.pi / 2, (0.0, -0.15)), (0.0, (0.0, 0.3))):
        cur = ConstantCurrent(vx, vy, 0.05)
        s = integrate(
            p,
            PlantState.at_rest(0.0, 0.0, -5.0, theta),
            [(4.0, 1.0, 0.0)] * n,
            cur.forcing(0, h_us, n),
            h_us * 1e-6,
        )
        along = vx * math.cos(theta) + vy * math.sin(theta)
        u_still = 1.0  # terminal surge speed at 4 N in still water
        w_still = (-p.c1 - math.sqrt(p.c1**2 - 4 * p.c2 * p.c3 * 1.0)) / (2 * p.c2)
        assert s.u == pytest.approx(u_still + along, abs=1e-6)
        assert s.w == pytest.approx(w_still + 0.05, abs=1e-6)
        # ground velocity (ẋ, ẏ) = u (cos θ, sin θ): the cross-heading part is not carried
        ground = (s.u * math.cos(s.theta), s.u * math.sin(s.theta))
        assert math.hypot(*ground) == pytest.approx(u_still + along, abs=1e-6)


def test_constant_current_validation() -> None:
    with pytest.raises(PlantParameterError, match="vy"):
        ConstantCurrent(0.1, math.nan)


def test_sum_adds_parts() -> None:
    e = Eq48Disturbance(2.0)
    g = GaussMarkov(0.3, 0.5, seed=5)
    c = ConstantCurrent(0.1, 0.2, -0.1)
    s = Sum(e, GaussMarkov(0.3, 0.5, seed=5), c)
    t = 33_000_000
    expected = tuple(a + b for a, b in zip(e.omega(t), g.omega(t), strict=True))
    assert s.omega(t) == pytest.approx(expected, abs=1e-15)
    assert s.water_velocity(t) == (0.1, 0.2, -0.1)
    fs = s.forcing(t, 2000, 5)
    fe, fg = e.forcing(t, 2000, 5), g.forcing(t, 2000, 5)
    for f, a, b in zip(fs, fe, fg, strict=True):
        assert f.omega_u0 == pytest.approx(a.omega_u0 + b.omega_u0, abs=1e-15)
        assert f.omega_w1 == pytest.approx(a.omega_w1 + b.omega_w1, abs=1e-15)
        assert (f.current_x, f.current_y, f.current_z) == (0.1, 0.2, -0.1)
    assert Sum().forcing(0, 2000, 2) == [ZERO_FORCING] * 2
    with pytest.raises(PlantParameterError, match="parts"):
        Sum(e, 3.0)  # type: ignore[arg-type]
