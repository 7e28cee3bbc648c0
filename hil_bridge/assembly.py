"""The composition root: the only place that builds the rig from a typed config and ports.

Every mode (:mod:`hil_bridge.modes`) picks its ports — emulated links in virtual time, ptys
and a CAN hub, or real devices — and asks this module for the parts: the planner, the
plant with its disturbances and sensors, the plant's CAN nodes and the Jetson node
(:func:`build_world`), and the STM32 firmware app with its control law
(:func:`build_firmware`). The in-process mode uses the control law and the plant directly
(:func:`make_control_law`, :func:`make_plant`, :func:`make_sensors`). Nothing here drives
time or does I/O of its own.

Seeds: stream ``seed·8 + n`` for the n-th random process (1 model uncertainty, 2
Gauss–Markov, 3–5 sensors, 6 UART jitter, 7 CAN faults), so adding one never shifts another.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from firmware_py.jetson.node import JetsonNode
from firmware_py.jetson.planner import Planner
from firmware_py.reference.params import ControllerKind, ControllerParams, NominalModel
from firmware_py.stm32.app import AppConfig, FirmwareApp
from firmware_py.stm32.binding import FixedControlLaw
from firmware_py.stm32.chain import FixedControlChain
from firmware_py.stm32.hal import CanPort, Clock, Hal, SerialPort
from firmware_py.tick import FloatFirmware, TickFirmware
from hil_bridge import config
from hil_bridge.config import Config
from hil_bridge.plant_node import PlantNode
from hil_bridge.ports.gcs import GcsEndpoint
from protocols.mavlink_codec import DEFAULT_SIGNING_KEY, SigningConfig
from sim_plant.disturbances import ConstantCurrent, Disturbance, Eq48Disturbance, GaussMarkov, Sum
from sim_plant.params import PlantParams
from sim_plant.plant import Plant
from sim_plant.sensors import DepthSensor, Imu, PositionFix, SensorParams

# --- the planner and the plant ---------------------------------------------------------------


def make_planner(cfg: Config) -> Planner:
    """The reference trajectory of the scenario."""
    return Planner.from_name(
        cfg.trajectory.kind, duration_s=cfg.duration_s, **config.trajectory_params(cfg)
    )


def make_controller_params(cfg: Config) -> ControllerParams:
    """Controller parameters: the paper's, with the scenario's control-law choice."""
    return ControllerParams(kind=ControllerKind(cfg.controller))


def make_plant_params(cfg: Config) -> PlantParams:
    """Plant coefficients: nominal, scaled and randomly perturbed as the scenario says."""
    u = cfg.uncertainty
    params = PlantParams().scaled(damping=u.damping_scale, gain=u.gain_scale)
    if u.random_rel > 0.0:
        rng = np.random.default_rng([cfg.seed, 1])  # stream 1: model uncertainty
        params = params.perturbed(rng, u.random_rel)
    return params


def make_disturbance(cfg: Config) -> Disturbance:
    """Eq. 48 plus the optional current and Gauss–Markov process."""
    parts: list[Disturbance] = [Eq48Disturbance(cfg.beta)]
    d = cfg.disturbance
    vx, vy, vz = d.current
    if vx or vy or vz:
        parts.append(ConstantCurrent(vx, vy, vz))
    if any(d.gm_sigma):
        parts.append(GaussMarkov(tuple(d.gm_sigma), d.gm_tau_s, seed=cfg.seed * 8 + 2))
    return parts[0] if len(parts) == 1 else Sum(*parts)


def initial_pose(cfg: Config, planner: Planner) -> tuple[float, float, float, float]:
    """The scenario's initial pose, defaulting to the paper's start for the trajectory."""
    x0, y0, z0, th0 = planner.initial_pose
    i = cfg.initial
    return (
        x0 if i.x is None else i.x,
        y0 if i.y is None else i.y,
        z0 if i.z is None else i.z,
        th0 if i.theta is None else i.theta,
    )


def make_plant(cfg: Config, planner: Planner) -> Plant:
    """The TASR plant at the scenario's initial pose, with its disturbances."""
    return Plant(
        make_plant_params(cfg),
        initial_pose(cfg, planner),
        make_disturbance(cfg),
        substep_us=cfg.plant.substep_us,
    )


@dataclass
class Sensors:
    """The robot's three sensors (the in-process loop holds their last readings)."""

    position: PositionFix
    depth: DepthSensor
    imu: Imu
    last: dict[str, Any] = field(default_factory=dict)


def make_sensors(cfg: Config) -> Sensors:
    """Position fix, depth and IMU yaw, with the scenario's periods and noise."""
    s, seed = cfg.sensors, cfg.seed
    return Sensors(
        position=PositionFix(
            SensorParams(
                period_us=s.position_period_us,
                noise_std=s.position_noise_m,
                quantization=s.position_quantization_m,
            ),
            seed=seed * 8 + 3,
        ),
        depth=DepthSensor(
            SensorParams(noise_std=s.depth_noise_m, quantization=s.depth_quantization_m),
            seed=seed * 8 + 4,
        ),
        imu=Imu(
            SensorParams(noise_std=s.yaw_noise_rad, quantization=s.yaw_quantization_rad),
            seed=seed * 8 + 5,
        ),
    )


# --- the control law and the firmware ---------------------------------------------------------


def _float_law(cfg: Config) -> TickFirmware:
    # the config refuses firmware = float with the full actuator chain
    return FloatFirmware(make_controller_params(cfg))


def _fixed_law(cfg: Config) -> TickFirmware:
    """The fixed-point STM32 law alone (ideal actuators) or the whole chain with thrust
    allocation and PWM (actuators = "full")."""
    if cfg.actuators == "full":
        return FixedControlChain(make_controller_params(cfg))
    return FixedControlLaw(make_controller_params(cfg))


CONTROL_LAWS: dict[str, Callable[[Config], TickFirmware]] = {
    "float": _float_law,
    "fixed": _fixed_law,
}


def make_control_law(cfg: Config) -> TickFirmware:
    """The control-law implementation the scenario's ``firmware`` selects (a registry)."""
    return CONTROL_LAWS[cfg.firmware](cfg)


def signing_config(cfg: Config) -> SigningConfig | None:
    """The link's MAVLink signing configuration (None when signing is off)."""
    if not cfg.link.signing:
        return None
    key = cfg.link.signing_key  # 64 hex digits or '' (checked by the config)
    return SigningConfig(key=bytes.fromhex(key) if key else DEFAULT_SIGNING_KEY)


def app_config(cfg: Config) -> AppConfig:
    """The firmware configuration a scenario gives (every mode and replay share it)."""
    return AppConfig(
        telemetry_profile=cfg.link.telemetry,
        signing=signing_config(cfg),
        send_tau_frame=cfg.actuators == "ideal",
    )


def build_firmware(cfg: Config, hal: Hal) -> FirmwareApp:
    """The STM32 firmware app on ``hal``; a fresh control law each time it starts TRACKING."""
    return FirmwareApp(hal, lambda: make_control_law(cfg), app_config(cfg))


# --- the world: plant nodes, Jetson, ground station ---------------------------------------------


@dataclass(frozen=True, slots=True)
class WorldPorts:
    """The ports the world's nodes talk through (chosen by the mode)."""

    clock: Clock
    jetson_uart: SerialPort  # the Jetson's end of the UART
    act_can: CanPort  # the actuator node's CAN port
    imu_can: CanPort
    depth_can: CanPort
    gcs: GcsEndpoint | None = None  # the ground-station endpoint, if any


@dataclass(frozen=True, slots=True)
class World:
    """Everything on the world's side of the firmware's HAL."""

    planner: Planner
    jetson: JetsonNode
    plant_node: PlantNode
    nominal: NominalModel  # the controller's nominal model (for the true lumped disturbance)


def make_gcs(cfg: Config) -> GcsEndpoint | None:
    """The ground-station endpoint of ``gcs.url`` (loopback only), or None."""
    return GcsEndpoint(cfg.gcs.url) if cfg.gcs.url else None


def build_world(cfg: Config, ports: WorldPorts) -> World:
    """Planner, Jetson node, plant and its sensor and actuator nodes on ``ports``."""
    planner = make_planner(cfg)
    gcs = ports.gcs
    jetson = JetsonNode(
        planner,
        ports.clock,
        ports.jetson_uart,
        signing_config(cfg),
        gcs_out=gcs.forward if gcs is not None else None,
        gcs_in=gcs.poll if gcs is not None else None,
    )
    sensors = make_sensors(cfg)
    node = PlantNode(
        make_plant(cfg, planner),
        imu=sensors.imu,
        depth=sensors.depth,
        fix=sensors.position,
        act_port=ports.act_can,
        imu_port=ports.imu_can,
        depth_port=ports.depth_can,
        ideal_actuators=cfg.actuators == "ideal",
        on_fix=jetson.set_fix,
    )
    return World(planner, jetson, node, make_controller_params(cfg).model)
