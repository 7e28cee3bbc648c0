"""PlantParams: nominal values (SPEC §1), validation, scaled and perturbed copies."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sim_plant.errors import PlantError, PlantParameterError
from sim_plant.params import COEFFICIENT_FIELDS, DAMPING_FIELDS, GAIN_FIELDS, PlantParams


def test_nominal_values_are_the_specified_ones() -> None:
    p = PlantParams()
    assert (p.a1, p.a2, p.a3) == (-1.92, -7.68, 2.4)
    assert (p.b1, p.b2, p.b3) == (-2.4, -11.6, 476.2)
    assert (p.c1, p.c2, p.c3) == (-2.24, -8.96, 2.8)
    assert (p.tau_u_max, p.tau_w_max, p.tau_r_max) == (4.0, 4.0, 0.5)


@pytest.mark.parametrize("name", DAMPING_FIELDS)
def test_positive_damping_is_refused(name: str) -> None:
    with pytest.raises(PlantParameterError) as info:
        PlantParams(**{name: 0.1})
    msg = str(info.value)
    assert name in msg and "0.1" in msg and "≤ 0" in msg
    assert isinstance(info.value, PlantError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("name", [*GAIN_FIELDS, "tau_u_max", "tau_w_max", "tau_r_max"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_non_positive_gain_or_bound_is_refused(name: str, bad: float) -> None:
    with pytest.raises(PlantParameterError, match=name):
        PlantParams(**{name: bad})


def test_non_number_is_refused() -> None:
    with pytest.raises(PlantParameterError, match="finite real number"):
        PlantParams(a3="2.4")  # type: ignore[arg-type]


def test_zero_damping_is_allowed() -> None:
    assert PlantParams(a1=0.0, a2=0.0).a1 == 0.0


def test_scaled_multiplies_damping_and_gains() -> None:
    p = PlantParams()
    q = p.scaled(damping=1.5, gain=0.8)
    for name in DAMPING_FIELDS:
        assert getattr(q, name) == pytest.approx(1.5 * getattr(p, name), rel=1e-15)
    for name in GAIN_FIELDS:
        assert getattr(q, name) == pytest.approx(0.8 * getattr(p, name), rel=1e-15)
    assert (q.tau_u_max, q.tau_w_max, q.tau_r_max) == (4.0, 4.0, 0.5)
    assert p.scaled() == p


@pytest.mark.parametrize(("damping", "gain"), [(-0.1, 1.0), (1.0, 0.0), (1.0, -2.0)])
def test_scaled_refuses_sign_flips(damping: float, gain: float) -> None:
    with pytest.raises(PlantParameterError):
        PlantParams().scaled(damping=damping, gain=gain)


def test_perturbed_is_seeded_bounded_and_independent() -> None:
    p = PlantParams()
    a = p.perturbed(np.random.default_rng(11), 0.2)
    b = p.perturbed(np.random.default_rng(11), 0.2)
    c = p.perturbed(np.random.default_rng(12), 0.2)
    assert a == b
    assert a != c
    factors = [getattr(a, n) / getattr(p, n) for n in COEFFICIENT_FIELDS]
    assert all(0.8 <= f <= 1.2 for f in factors)
    assert len(set(factors)) == len(factors)  # one independent draw per coefficient
    # the draws are 1 + U(-rel, rel) in the documented field order
    expected = 1.0 + np.random.default_rng(11).uniform(-0.2, 0.2, size=9)
    np.testing.assert_allclose(factors, expected, rtol=1e-14)
    assert (a.tau_u_max, a.tau_r_max) == (p.tau_u_max, p.tau_r_max)


def test_perturbed_spread_over_many_draws() -> None:
    rng = np.random.default_rng(5)
    f = np.array([PlantParams().perturbed(rng, 0.3).b3 / 476.2 for _ in range(2000)])
    assert f.min() >= 0.7 and f.max() <= 1.3
    assert f.std() == pytest.approx(0.6 / math.sqrt(12), rel=0.06)  # uniform std


@pytest.mark.parametrize("rel", [-0.1, 1.0, 2.0, math.nan])
def test_perturbed_refuses_bad_spread(rel: float) -> None:
    with pytest.raises(PlantParameterError, match="rel"):
        PlantParams().perturbed(np.random.default_rng(0), rel)


def test_perturbed_needs_a_generator() -> None:
    with pytest.raises(PlantParameterError, match="Generator"):
        PlantParams().perturbed(0, 0.1)  # type: ignore[arg-type]


def test_params_are_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        PlantParams().a1 = 0.0  # type: ignore[misc]
