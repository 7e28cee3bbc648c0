"""The in-process closed loop: planner → firmware → plant → sensors → firmware, per tick.

No links here: the firmware's HAL is bound in-process (the firmware-in-the-loop run over
emulated UART and CAN links builds on the same pieces). Time is the integer tick index
times 20,000 µs; nothing reads the wall clock except the reported wall time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from firmware_py.jetson.planner import Planner
from firmware_py.reference.backstepping import Pose, body_errors
from firmware_py.reference.params import ControllerKind, ControllerParams
from firmware_py.signals import CONTROL_PERIOD_S, CONTROL_PERIOD_US, Measurement
from firmware_py.stm32.binding import FixedControlLaw
from firmware_py.stm32.chain import FixedControlChain
from firmware_py.tick import FloatFirmware, TickFirmware
from hil_bridge import config, metrics
from hil_bridge.config import Config
from hil_bridge.errors import ScenarioError
from hil_bridge.timeseries import TimeSeries
from sim_plant.disturbances import (
    ConstantCurrent,
    Disturbance,
    Eq48Disturbance,
    GaussMarkov,
    Sum,
)
from sim_plant.dynamics import accelerations
from sim_plant.params import PlantParams
from sim_plant.plant import Plant
from sim_plant.sensors import DepthSensor, Imu, PositionFix, SensorParams

ProgressFn = Callable[[int, int], None]


def make_planner(scn: Config) -> Planner:
    """The reference trajectory of the scenario."""
    return Planner.from_name(
        scn.trajectory.kind, duration_s=scn.duration_s, **config.trajectory_params(scn)
    )


def make_controller_params(scn: Config) -> ControllerParams:
    """Controller parameters: the paper's, with the scenario's control-law choice."""
    return ControllerParams(kind=ControllerKind(scn.controller))


def make_plant_params(scn: Config) -> PlantParams:
    """Plant coefficients: nominal, scaled and randomly perturbed as the scenario says."""
    params = PlantParams().scaled(
        damping=scn.uncertainty.damping_scale, gain=scn.uncertainty.gain_scale
    )
    rel = scn.uncertainty.random_rel
    if rel > 0.0:
        rng = np.random.default_rng([scn.seed, 1])  # stream 1: model uncertainty
        params = params.perturbed(rng, rel)
    return params


def make_disturbance(scn: Config) -> Disturbance:
    """Eq. 48 plus the optional current and Gauss–Markov process."""
    parts: list[Disturbance] = [Eq48Disturbance(scn.beta)]
    vx, vy, vz = scn.disturbance.current
    if vx or vy or vz:
        parts.append(ConstantCurrent(vx, vy, vz))
    sigma = tuple(scn.disturbance.gm_sigma)
    if any(sigma):
        parts.append(GaussMarkov(sigma, scn.disturbance.gm_tau_s, seed=scn.seed * 8 + 2))
    return parts[0] if len(parts) == 1 else Sum(*parts)


def initial_pose(scn: Config, planner: Planner) -> tuple[float, float, float, float]:
    """The scenario's initial pose, defaulting to the paper's start for the trajectory."""
    x0, y0, z0, th0 = planner.initial_pose
    i = scn.initial
    return (
        x0 if i.x is None else i.x,
        y0 if i.y is None else i.y,
        z0 if i.z is None else i.z,
        th0 if i.theta is None else i.theta,
    )


def make_firmware(scn: Config) -> TickFirmware:
    """The firmware implementation the scenario selects (registry by name)."""
    name = scn.firmware
    factory = FIRMWARES.get(name)
    if factory is None:
        raise ScenarioError("firmware", name, f"one of {', '.join(sorted(FIRMWARES))}")
    return factory(scn)


def _float_firmware(scn: Config) -> TickFirmware:
    if scn.actuators != "ideal":
        raise ScenarioError(
            "actuators",
            scn.actuators,
            "'ideal' with firmware = 'float' (the golden model has no allocation or PWM; "
            "use firmware = 'fixed' for the full actuator chain)",
        )
    return FloatFirmware(make_controller_params(scn))


FIRMWARES: dict[str, Callable[[Config], TickFirmware]] = {"float": _float_firmware}


def _fixed_firmware(scn: Config) -> TickFirmware:
    """The fixed-point STM32 firmware: the control law alone (ideal actuators) or the whole
    chain with thrust allocation and PWM (actuators = "full")."""
    if scn.actuators == "full":
        return FixedControlChain(make_controller_params(scn))
    return FixedControlLaw(make_controller_params(scn))


FIRMWARES["fixed"] = _fixed_firmware


@dataclass
class Sensors:
    """The robot's three sensors, sampled every tick with a zero-order hold."""

    position: PositionFix
    depth: DepthSensor
    imu: Imu
    last: dict[str, Any] = field(default_factory=dict)


def make_sensors(scn: Config) -> Sensors:
    """Position fix, depth and IMU yaw, with the scenario's periods and noise."""
    seed = scn.seed
    return Sensors(
        position=PositionFix(
            SensorParams(
                period_us=scn.sensors.position_period_us,
                noise_std=scn.sensors.position_noise_m,
                quantization=scn.sensors.position_quantization_m,
            ),
            seed=seed * 8 + 3,
        ),
        depth=DepthSensor(
            SensorParams(
                noise_std=scn.sensors.depth_noise_m,
                quantization=scn.sensors.depth_quantization_m,
            ),
            seed=seed * 8 + 4,
        ),
        imu=Imu(
            SensorParams(
                noise_std=scn.sensors.yaw_noise_rad,
                quantization=scn.sensors.yaw_quantization_rad,
            ),
            seed=seed * 8 + 5,
        ),
    )


@dataclass
class RunResult:
    """What one run produced."""

    scenario: Config
    series: TimeSeries
    summary: dict[str, Any]
    wall_s: float  # [s] wall time of the tick loop


def run(scn: Config, progress: ProgressFn | None = None) -> RunResult:
    """Run the scenario's closed loop to its end."""
    planner = make_planner(scn)
    n_ticks = planner.tick_count
    plant_params = make_plant_params(scn)
    x0, y0, z0, th0 = initial_pose(scn, planner)
    plant = Plant(
        plant_params,
        (x0, y0, z0, th0),
        make_disturbance(scn),
        substep_us=scn.plant.substep_us,
    )
    sensors = make_sensors(scn)
    firmware = make_firmware(scn)
    nominal = make_controller_params(scn).model
    ideal = scn.actuators == "ideal"

    ts = TimeSeries(n_ticks)
    data = ts.data
    col = ts.index
    c_t, c_truth, c_ref = col["t_s"], col["x"], col["x_r"]
    c_ctl, c_f, c_tau = col["x_e"], col["f_u"], col["tau_u"]
    report_every = max(1, n_ticks // 50)
    t_wall = time.perf_counter()
    for k in range(n_ticks):
        t_us = k * CONTROL_PERIOD_US
        s = plant.state
        meas = _measure(sensors, t_us, s)
        ref = planner.reference(t_us)
        res = firmware.tick(meas, ref)
        if ideal:
            act = res.applied
            plant.step(act.tau_u, act.tau_w, act.tau_r, CONTROL_PERIOD_US)
            tau_act = (act.tau_u, act.tau_w, act.tau_r)
        else:
            if res.pulses_us is None:
                raise ScenarioError("actuators", "full", "a firmware that outputs PWM")
            tau_act = plant.actuator_wrench()
            plant.step_pwm(res.pulses_us, CONTROL_PERIOD_US)
        # true lumped disturbance of each LESO channel: true acceleration − b_nom·τ
        omega = plant.disturbance.omega(t_us)
        water = plant.disturbance.water_velocity(t_us)
        du, dr, dw = accelerations(plant_params, s, tau_act, omega, water)
        o = res.control
        row = data[k]
        row[c_t] = t_us * 1e-6
        row[c_truth : c_truth + 7] = (s.x, s.y, s.z, s.theta, s.u, s.r, s.w)
        row[c_ref : c_ref + 7] = (ref.x, ref.y, ref.z, ref.theta, ref.u, ref.r, ref.w)
        e = body_errors(Pose(ref.x, ref.y, ref.z, ref.theta), Pose(s.x, s.y, s.z, s.theta))
        row[c_ctl : c_ctl + 21] = (
            e.x_e, e.y_e, e.z_e, e.theta_e, o.u_d, o.r_d, o.w_d, o.u_d_dot, o.r_d_dot,
            o.w_d_dot, o.td_u_v1, o.td_r_v1, o.z1u, o.z2u, o.z3u, o.z1r, o.z2r, o.z3r,
            o.z1w, o.z2w, o.z3w,
        )  # fmt: skip
        row[c_f : c_f + 3] = (
            du - nominal.a3 * tau_act[0],
            dr - nominal.b3 * tau_act[2],
            dw - nominal.c3 * tau_act[1],
        )
        row[c_tau : c_tau + 9] = (
            o.tau_u, o.tau_w, o.tau_r, o.tau_u_cmd, o.tau_w_cmd, o.tau_r_cmd, *tau_act,
        )  # fmt: skip
        ts.rows = k + 1
        if progress is not None and (k % report_every == 0 or k == n_ticks - 1):
            progress(k + 1, n_ticks)
    wall = time.perf_counter() - t_wall
    summary = summarize(scn, ts)
    report = getattr(firmware, "allocation_report", None)
    if report is not None:
        summary["allocation"] = report(ts.rows)
    return RunResult(scn, ts, summary, wall)


def _measure(sensors: Sensors, t_us: int, s: Any) -> Measurement:
    """Sample the sensors (holding the last reading between samples)."""
    last = sensors.last
    pos = sensors.position.sample(t_us, s)
    if pos is not None:
        last["x"], last["y"] = pos.x, pos.y
    dep = sensors.depth.sample(t_us, s)
    if dep is not None:
        last["z"] = dep.z
    imu = sensors.imu.sample(t_us, s)
    if imu is not None:
        last["yaw"] = imu.yaw
    if len(last) < 4:  # before a sensor's first sample, the firmware sees its boot value
        last.setdefault("x", s.x)
        last.setdefault("y", s.y)
        last.setdefault("z", s.z)
        last.setdefault("yaw", math.remainder(s.theta, 2 * math.pi))
    return Measurement(t_us, last["x"], last["y"], last["z"], last["yaw"], s.u, s.r, s.w)


def summarize(scn: Config, ts: TimeSeries) -> dict[str, Any]:
    """The run's ``summary.json`` content: a pure function of the scenario and its seed."""
    series = {name: ts.col(name) for name in ts.index}
    settle = scn.settle_s
    bounds = make_controller_params(scn).bounds
    duration = ts.rows * CONTROL_PERIOD_S
    return {
        "scenario": scn.name,
        "source": scn.source,
        "controller": scn.controller,
        "firmware": scn.firmware,
        "actuators": scn.actuators,
        "trajectory": scn.trajectory.kind,
        "beta": scn.beta,
        "duration_s": duration,
        "ticks": ts.rows,
        "seed": scn.seed,
        "settle_s": settle,
        "rms": metrics.error_rms(series),
        "rms_settled": metrics.error_rms(series, settle),
        "tau": metrics.saturation(
            series, {"u": bounds.tau_u_max, "w": bounds.tau_w_max, "r": bounds.tau_r_max}
        ),
        "td_rms_settled": metrics.td_tracking_rms(series, settle, CONTROL_PERIOD_S),
        "leso_after_10s": metrics.leso_tracking(series, 10.0),
        "parameters": scn.to_dict(),
    }
