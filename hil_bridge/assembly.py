"""The composition root: the only place that builds the rig from a typed config and ports.

Every mode (:mod:`hil_bridge.modes`) picks its ports — emulated links in virtual time, ptys
and a CAN hub, or real devices — and asks this module for the parts: the planner, the
plant with its disturbances and sensors, the plant's CAN nodes and the Jetson node
(:func:`build_world`), and the STM32 firmware app with its control law
(:func:`build_firmware`). The in-process mode uses the control law and the plant directly
(:func:`make_control_law`, :func:`make_plant`, :func:`make_sensors`). Nothing here drives
time or does I/O of its own.

Seeds: stream ``seed·8 + n`` for the n-th random process (0 the DVL, 1 model uncertainty,
2 Gauss–Markov, 3–5 sensors, 6 UART jitter, 7 CAN faults), so adding one never shifts another.
The i-th scheduled fault (:mod:`hil_bridge.faults`) draws from ``default_rng([seed, 16 + i])``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np

from firmware_py.jetson.node import JetsonNode
from firmware_py.jetson.planner import Planner
from firmware_py.reference.params import ControllerKind, ControllerParams, NominalModel
from firmware_py.stm32.app import AppConfig, FirmwareApp
from firmware_py.stm32.binding import FixedControlLaw
from firmware_py.stm32.c_app import CFirmwareApp
from firmware_py.stm32.c_law import CControlChain, CControlLaw
from firmware_py.stm32.chain import FixedControlChain
from firmware_py.stm32.hal import CanPort, Clock, Hal, NvStorage, SerialPort
from firmware_py.tick import FloatFirmware, TickFirmware
from hil_bridge import config
from hil_bridge.config import Config
from hil_bridge.plant_node import PlantNode
from hil_bridge.ports.gcs import GcsEndpoint
from hil_bridge.ports.nvstorage import FileNvStorage, MemoryNvStorage, StoredSigningTime
from protocols.mavlink_codec import DEFAULT_INITIAL_TIMESTAMP, DEFAULT_SIGNING_KEY, SigningConfig
from protocols.secoc import PwmVerifier
from protocols.signing_time import parse_start
from sim_plant.disturbances import ConstantCurrent, Disturbance, Eq48Disturbance, GaussMarkov, Sum
from sim_plant.params import PlantParams
from sim_plant.plant import Plant
from sim_plant.sensors import (
    DepthReading,
    DepthSensor,
    Dvl,
    DvlReading,
    Imu,
    ImuReading,
    PositionFix,
    PositionReading,
    Sensor,
    SensorParams,
)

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
    """The robot's sensors (the in-process loop holds their last readings)."""

    position: Sensor[PositionReading]
    depth: Sensor[DepthReading]
    imu: Sensor[ImuReading]  # yaw and yaw rate
    dvl: Sensor[DvlReading]  # surge and heave velocity (the BSC baseline's feedback)
    last: dict[str, Any] = field(default_factory=dict)


def make_sensors(cfg: Config) -> Sensors:
    """Position fix, depth, IMU yaw and yaw rate, and DVL, with the scenario's periods,
    noise and resolution."""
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
            yaw_rate=True,
            rate_noise_std=s.yaw_rate_noise_rad_s,
            rate_quantization=s.yaw_rate_quantization_rad_s,
        ),
        dvl=Dvl(
            SensorParams(
                period_us=s.dvl_period_us,
                noise_std=s.dvl_noise_m_s,
                quantization=s.dvl_quantization_m_s,
            ),
            seed=seed * 8,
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


def _c_law(cfg: Config) -> TickFirmware:
    """The C firmware's law (firmware_c/, built natively on first use), bit-exact with
    ``fixed``: alone, or the whole chain (actuators = "full")."""
    if cfg.actuators == "full":
        return CControlChain(make_controller_params(cfg))
    return CControlLaw(make_controller_params(cfg))


CONTROL_LAWS: dict[str, Callable[[Config], TickFirmware]] = {
    "float": _float_law,
    "fixed": _fixed_law,
    "c": _c_law,
    "qemu": _fixed_law,  # the image's law is the C one, bit-exact with fixed (ports/qemu.py)
}


def make_control_law(cfg: Config) -> TickFirmware:
    """The control-law implementation the scenario's ``firmware`` selects (a registry)."""
    return CONTROL_LAWS[cfg.firmware](cfg)


def session_start(cfg: Config) -> int:
    """What the nodes' real-time clocks read at t = 0 [10 µs since 2015-01-01]: the
    scenario's ``clock.start`` (checked by the config), 2024-01-01 when it gives none."""
    return parse_start(cfg.clock.start) if cfg.clock.start else DEFAULT_INITIAL_TIMESTAMP


def make_storage(cfg: Config, node: str) -> NvStorage:
    """Node ``node``'s persistent storage: a file in ``clock.state_dir``, or fresh memory."""
    if cfg.clock.state_dir:
        return FileNvStorage(Path(cfg.clock.state_dir), node)
    return MemoryNvStorage()


def signing_config(cfg: Config) -> SigningConfig | None:
    """The link's MAVLink signing configuration (None when signing is off)."""
    if not cfg.link.signing:
        return None
    key = cfg.link.signing_key  # 64 hex digits or '' (checked by the config)
    return SigningConfig(
        key=bytes.fromhex(key) if key else DEFAULT_SIGNING_KEY,
        initial_timestamp=session_start(cfg),
    )


def make_pwm_verifier(cfg: Config, store: StoredSigningTime) -> PwmVerifier:
    """The actuator node's check of the STM32's authenticated commands: its clock is its RTC
    (the session's time), never behind the signing time in its storage."""
    expected = [f"PWM_CMD_{k}" for k in range(5)]
    if cfg.actuators == "ideal":
        expected.append("TAU_ACHIEVED")
    return PwmVerifier(store.boot_clock(session_start(cfg)), expected)


def app_config(cfg: Config) -> AppConfig:
    """The firmware configuration a scenario gives (every mode and replay share it)."""
    return AppConfig(
        telemetry_profile=cfg.link.telemetry,
        signing=signing_config(cfg),
        send_tau_frame=cfg.actuators == "ideal",
        session_start=session_start(cfg),
        # the BSC baseline has no observer: it needs the DVL's velocities to run
        velocity_required=cfg.controller == "bsc",
    )


def build_firmware(cfg: Config, hal: Hal) -> FirmwareApp:
    """The STM32 firmware app on ``hal``; a fresh control law each time it starts TRACKING.
    A HAL without persistent storage gets the STM32's (:func:`make_storage`)."""
    if hal.nv is None:
        hal.nv = make_storage(cfg, "stm32")
    return FIRMWARE_APPS[cfg.firmware](hal, lambda: make_control_law(cfg), app_config(cfg))


def _c_app(hal: Hal, factory: Callable[[], TickFirmware], app_cfg: AppConfig) -> FirmwareApp:
    """The whole STM32 app in C (firmware_c/src/app.c): FirmwareApp's interface, duck-typed."""
    return cast(FirmwareApp, CFirmwareApp(hal, factory, app_cfg))


# the firmware app each ``firmware`` runs: the Python app around the float or fixed-point law,
# or the C app with its C law
FIRMWARE_APPS: dict[str, Callable[[Hal, Callable[[], TickFirmware], AppConfig], FirmwareApp]] = {
    "float": FirmwareApp,
    "fixed": FirmwareApp,
    "c": _c_app,
    "qemu": _c_app,  # the image's app, natively (a replay of a qemu run's scenario)
}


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
    dvl_can: CanPort = field(kw_only=True)  # the DVL node's CAN port (named: it came last)
    jetson_clock: Clock | None = None  # the Jetson's own clock (None: ``clock``)
    jetson_nv: NvStorage | None = None  # the Jetson's persistent storage (kept over restarts)


@dataclass(frozen=True, slots=True)
class World:
    """Everything on the world's side of the firmware's HAL."""

    planner: Planner
    jetson: JetsonNode
    plant_node: PlantNode
    nominal: NominalModel  # the controller's nominal model (for the true lumped disturbance)


class WorldFaults(Protocol):
    """The faults of a run on the world's side (:class:`hil_bridge.faults.runtime.
    FaultRuntime`): they wrap the ports and sensors, then attach to the assembled world."""

    def wrap_ports(self, ports: WorldPorts) -> WorldPorts:
        """The ports behind the fault wrappers."""
        ...

    def wrap_sensors(self, sensors: Sensors) -> Sensors:
        """The sensors behind the fault wrappers."""
        ...

    def attach(self, world: World) -> None:
        """Install the faults on the assembled world."""
        ...


def make_gcs(cfg: Config) -> GcsEndpoint | None:
    """The ground-station endpoint of ``gcs.url`` (loopback only), or None."""
    return GcsEndpoint(cfg.gcs.url) if cfg.gcs.url else None


def make_jetson(
    cfg: Config, planner: Planner, ports: WorldPorts, *, clock_reset: bool = False
) -> JetsonNode:
    """The Jetson's link node on ``ports`` (a fresh one boots after a crash, on the same
    storage; ``clock_reset``: its real-time clock lost the time and reads 2015-01-01)."""
    gcs = ports.gcs
    return JetsonNode(
        planner,
        ports.jetson_clock if ports.jetson_clock is not None else ports.clock,
        ports.jetson_uart,
        signing_config(cfg),
        gcs_out=gcs.forward if gcs is not None else None,
        gcs_in=gcs.poll if gcs is not None else None,
        nv=ports.jetson_nv,
        clock_reset=clock_reset,
    )


def build_world(cfg: Config, ports: WorldPorts, faults: WorldFaults | None = None) -> World:
    """Planner, Jetson node, plant and its sensor and actuator nodes on ``ports``; with
    ``faults``, the ports and sensors go behind its wrappers and it attaches to the world."""
    if ports.jetson_nv is None:
        ports = dataclasses.replace(ports, jetson_nv=make_storage(cfg, "jetson"))
    if faults is not None:
        ports = faults.wrap_ports(ports)
    planner = make_planner(cfg)
    jetson = make_jetson(cfg, planner, ports)
    sensors = make_sensors(cfg)
    if faults is not None:
        sensors = faults.wrap_sensors(sensors)
    act_store = StoredSigningTime(make_storage(cfg, "act"))
    node = PlantNode(
        make_plant(cfg, planner),
        imu=sensors.imu,
        depth=sensors.depth,
        fix=sensors.position,
        dvl=sensors.dvl,
        act_port=ports.act_can,
        imu_port=ports.imu_can,
        depth_port=ports.depth_can,
        dvl_port=ports.dvl_can,
        ideal_actuators=cfg.actuators == "ideal",
        on_fix=jetson.set_fix,
        pwm_verifier=make_pwm_verifier(cfg, act_store),
        signing_store=act_store,
    )
    world = World(planner, jetson, node, make_controller_params(cfg).model)
    if faults is not None:
        faults.attach(world)
    return world
