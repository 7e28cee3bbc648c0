"""In-process mode: planner → control law → plant → sensors → control law, per tick.

No links: the firmware's control law is called directly with the sensors' last readings
(a zero-order hold) — the fix, depth, IMU yaw and yaw rate, and the DVL's velocities, with
the scenario's noise and resolution, as the CAN frames carry them in the other modes — and
its τ (or PWM, with the full actuator chain) acts on the plant for the next 20 ms. Time is
the integer tick index times 20,000 µs; nothing reads the wall clock except the reported
wall time. This is the loop the paper's tables are reproduced with; the lockstep mode with
ideal links reproduces it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from firmware_py.reference.backstepping import Pose, body_errors
from firmware_py.signals import CONTROL_PERIOD_US, Measurement
from firmware_py.tick import TickFirmware
from hil_bridge import assembly, full_chain
from hil_bridge.assembly import Sensors
from hil_bridge.config import Config
from hil_bridge.errors import ScenarioError
from hil_bridge.summary import RunResult, summarize, wall_timer
from hil_bridge.timeseries import TimeSeries
from sim_plant.dynamics import accelerations

ProgressFn = Callable[[int, int], None]


def run(
    cfg: Config, progress: ProgressFn | None = None, *, law: TickFirmware | None = None
) -> RunResult:
    """Run the scenario's closed loop to its end (with ``law`` instead of the scenario's)."""
    planner = assembly.make_planner(cfg)
    n_ticks = planner.tick_count
    plant = assembly.make_plant(cfg, planner)
    plant_params = plant.params
    sensors = assembly.make_sensors(cfg)
    firmware = assembly.make_control_law(cfg) if law is None else law
    if law is None:
        full_chain.record_demand(firmware)  # a caller's law records as the caller built it
    nominal = assembly.make_controller_params(cfg).model
    ideal = cfg.actuators == "ideal"

    ts = TimeSeries(n_ticks)
    data = ts.data
    col = ts.index
    c_t, c_truth, c_ref = col["t_s"], col["x"], col["x_r"]
    c_ctl, c_f, c_tau = col["x_e"], col["f_u"], col["tau_u"]
    report_every = max(1, n_ticks // 50)
    t_wall = wall_timer()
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
    wall = wall_timer() - t_wall
    summary = summarize(cfg, ts, "inprocess")
    summary.allocation = full_chain.allocation_section([firmware], ts.rows)
    demand = None
    if getattr(firmware, "capacity_trace", None) is not None:  # a chain that records
        rows = full_chain.capacity_rows([firmware], [True] * ts.rows)  # it ran every tick
        demand = full_chain.demand_from_rows(ts, cfg, rows) if rows is not None else None
    return RunResult(cfg, ts, summary, wall, demand)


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
        last["r"] = imu.yaw_rate if imu.yaw_rate is not None else 0.0
    vel = sensors.dvl.sample(t_us, s)
    if vel is not None:
        last["u"], last["w"] = vel.u, vel.w
    if len(last) < 7:  # before a sensor's first sample, the firmware sees its boot value
        last.setdefault("x", s.x)
        last.setdefault("y", s.y)
        last.setdefault("z", s.z)
        last.setdefault("yaw", math.remainder(s.theta, 2 * math.pi))
        last.setdefault("r", 0.0)  # the firmware's velocities before their first frame
        last.setdefault("u", 0.0)
        last.setdefault("w", 0.0)
    return Measurement(
        t_us, last["x"], last["y"], last["z"], last["yaw"], last["u"], last["r"], last["w"]
    )
