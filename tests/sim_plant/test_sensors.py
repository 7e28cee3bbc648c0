"""Sensors: period, latency, quantization, yaw wrap, seeded noise, depth and pressure, DVL."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_plant.dynamics import PlantState
from sim_plant.errors import PlantInputError, PlantParameterError
from sim_plant.sensors import (
    ATMOSPHERE_PA,
    DepthSensor,
    Dvl,
    Imu,
    PositionFix,
    SensorParams,
    depth_to_pressure_pa,
    pressure_to_depth_m,
    quantize,
    wrap_angle,
)


def truth_at(t_us: int) -> PlantState:
    """A state whose fields encode the time, so a reading shows when it was taken."""
    t = t_us * 1e-6
    return PlantState(t, -t, -0.5 * t, 0.1 * t, 0.0, 0.2, 0.0)


def test_ideal_defaults_sample_every_20_ms() -> None:
    s = PositionFix()
    got = {t: s.sample(t, truth_at(t)) for t in range(0, 100_001, 10_000)}
    taken = [t for t, r in got.items() if r is not None]
    assert taken == [0, 20_000, 40_000, 60_000, 80_000, 100_000]
    r = got[40_000]
    assert r is not None and (r.t_us, r.x, r.y) == (40_000, 0.04, -0.04)


def test_period_and_offset() -> None:
    s = DepthSensor(SensorParams(period_us=50_000, offset_us=5_000))
    taken = [t for t in range(0, 200_001, 5_000) if s.sample(t, truth_at(t)) is not None]
    assert taken == [5_000, 55_000, 105_000, 155_000]


def test_latency_delivers_the_old_truth() -> None:
    s = PositionFix(SensorParams(period_us=20_000, latency_us=30_000))
    out = {t: s.sample(t, truth_at(t)) for t in range(0, 200_001, 10_000)}
    assert [t for t, r in out.items() if r is not None] == list(range(30_000, 200_001, 20_000))
    r = out[110_000]
    assert r is not None and r.t_us == 80_000 and r.x == pytest.approx(0.08)


def test_sparse_calls_return_the_newest_and_count_the_rest() -> None:
    s = Imu(SensorParams(period_us=10_000, latency_us=25_000))
    for t in range(0, 60_001, 10_000):
        s.sample(t, truth_at(t))  # readings of 0..60 ms taken, 0..30 ms delivered
    r = s.sample(200_000, truth_at(200_000))  # 40, 50 and 60 ms arrive together
    assert r is not None and r.t_us == 60_000
    assert s.dropped == 2
    assert s.sample(210_000, truth_at(210_000)) is None  # 200 ms arrives at 225 ms
    late = s.sample(230_000, truth_at(230_000))
    assert late is not None and late.t_us == 200_000


def test_quantization() -> None:
    assert quantize(0.123456, 0.01) == pytest.approx(0.12)
    assert quantize(-0.126, 0.01) == pytest.approx(-0.13)
    assert quantize(0.123456, 0.0) == 0.123456
    s = PositionFix(SensorParams(quantization=0.05))
    r = s.sample(0, PlantState(1.2345, -0.0312, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert r is not None and (r.x, r.y) == pytest.approx((1.25, -0.05))
    d = DepthSensor(SensorParams(quantization=0.01)).sample(0, PlantState.at_rest(0, 0, -2.3456, 0))
    assert d is not None and d.depth == pytest.approx(2.35) and d.z == pytest.approx(-2.35)


@pytest.mark.parametrize(
    ("theta", "yaw"),
    [
        (0.5 + 6 * math.pi, 0.5),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (-1.5 * math.pi, 0.5 * math.pi),
        (3.5 * math.pi, -0.5 * math.pi),
        (-0.25, -0.25),
    ],
)
def test_imu_yaw_is_wrapped(theta: float, yaw: float) -> None:
    assert wrap_angle(theta) == pytest.approx(yaw, abs=1e-12)
    r = Imu().sample(0, PlantState.at_rest(0, 0, 0, theta))
    assert r is not None and r.yaw == pytest.approx(yaw, abs=1e-12)
    assert -math.pi < r.yaw <= math.pi
    assert r.yaw_rate is None


def test_imu_yaw_rate_and_quantized_yaw_stay_in_range() -> None:
    s = Imu(SensorParams(quantization=0.001), yaw_rate=True, rate_quantization=0.01)
    r = s.sample(0, PlantState(0, 0, 0, math.pi - 1e-5, 0, 0.123, 0))
    assert r is not None and -math.pi < r.yaw <= math.pi and r.yaw_rate == pytest.approx(0.12)


def test_seeded_noise_is_repeatable_and_has_the_std() -> None:
    def readings(seed: int) -> np.ndarray:
        s = PositionFix(SensorParams(noise_std=0.02), seed=seed)
        out = []
        for k in range(4000):
            t = k * 20_000
            r = s.sample(t, PlantState.at_rest(1.0, 2.0, 0, 0))
            assert r is not None
            out.append((r.x, r.y))
        return np.array(out)

    a, b, c = readings(1), readings(1), readings(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a[:, 0].mean() == pytest.approx(1.0, abs=0.002)
    assert a[:, 0].std() == pytest.approx(0.02, rel=0.05)
    assert a[:, 1].std() == pytest.approx(0.02, rel=0.05)
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 0.05  # independent axes


def test_imu_and_depth_noise_are_seeded() -> None:
    def imu(seed: int) -> list[float]:
        s = Imu(SensorParams(noise_std=0.01), seed=seed, yaw_rate=True, rate_noise_std=0.1)
        return [
            v
            for k in range(50)
            if (r := s.sample(k * 20_000, truth_at(0))) is not None
            for v in (r.yaw, r.yaw_rate or 0.0)
        ]

    def depth(seed: int) -> list[float]:
        s = DepthSensor(SensorParams(noise_std=0.01), seed=seed)
        return [r.z for k in range(50) if (r := s.sample(k * 20_000, truth_at(0))) is not None]

    assert imu(3) == imu(3) and imu(3) != imu(4)
    assert depth(3) == depth(3) and depth(3) != depth(4)


def test_depth_and_pressure() -> None:
    r = DepthSensor().sample(0, PlantState.at_rest(0, 0, -2.0, 0))
    assert r is not None
    assert (r.z, r.depth) == (-2.0, 2.0)
    assert r.pressure_pa == pytest.approx(ATMOSPHERE_PA + 1000.0 * 9.81 * 2.0)
    assert pressure_to_depth_m(depth_to_pressure_pa(17.5)) == pytest.approx(17.5)
    surface = DepthSensor(atmosphere_pa=100_000.0).sample(0, PlantState.at_rest(0, 0, 0.0, 0))
    assert surface is not None and surface.pressure_pa == 100_000.0 and surface.z == 0.0


def test_time_must_not_go_backwards() -> None:
    s = PositionFix()
    s.sample(40_000, truth_at(40_000))
    s.sample(40_000, truth_at(40_000))  # the same instant again is fine
    with pytest.raises(PlantInputError, match="t_us"):
        s.sample(39_999, truth_at(0))
    with pytest.raises(PlantInputError, match="t_us"):
        s.sample(50_000.0, truth_at(0))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"period_us": 0}, "period_us"),
        ({"latency_us": -1}, "latency_us"),
        ({"noise_std": -0.1}, "noise_std"),
        ({"quantization": math.nan}, "quantization"),
        ({"offset_us": 20_000}, "offset_us"),
        ({"period_us": 1.5}, "period_us"),
    ],
)
def test_bad_sensor_params_are_refused(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(PlantParameterError, match=field):
        SensorParams(**kwargs)  # type: ignore[arg-type]


def test_bad_sensor_options_are_refused() -> None:
    with pytest.raises(PlantParameterError, match="seed"):
        PositionFix(seed=-3)
    with pytest.raises(PlantParameterError, match="rate_noise_std"):
        Imu(rate_noise_std=-1.0)
    with pytest.raises(PlantParameterError, match="atmosphere_pa"):
        DepthSensor(atmosphere_pa=0.0)


def test_dvl_measures_surge_and_heave_with_its_noise_and_resolution() -> None:
    truth = PlantState(1.0, 2.0, -3.0, 0.4, 0.31234, 0.2, -0.05678)
    ideal = Dvl().sample(0, truth)
    assert ideal is not None and (ideal.t_us, ideal.u, ideal.w) == (0, 0.31234, -0.05678)
    q = Dvl(SensorParams(quantization=1e-4)).sample(0, truth)
    assert q is not None and q.u == pytest.approx(0.3123) and q.w == pytest.approx(-0.0568)
    assert round(q.u / 1e-4) * 1e-4 == q.u  # on the grid the DVL_VEL frame carries exactly
    # seeded noise on both axes, the same for a seed, another for another seed
    runs = []
    for seed in (7, 7, 8):
        d = Dvl(SensorParams(noise_std=0.01), seed=seed)
        runs.append([d.sample(t, truth) for t in range(0, 2_000_000, 20_000)])
    assert runs[0] == runs[1] != runs[2]
    u = np.array([r.u for r in runs[0] if r is not None])
    w = np.array([r.w for r in runs[0] if r is not None])
    assert u.std() == pytest.approx(0.01, rel=0.25) and w.std() == pytest.approx(0.01, rel=0.25)
    assert abs(float(np.corrcoef(u, w)[0, 1])) < 0.3  # independent axes
