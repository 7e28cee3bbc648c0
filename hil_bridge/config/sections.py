"""The typed scenario configuration: one frozen dataclass per section.

Each field is a declared parameter (:func:`~hil_bridge.config.fields.param`): its dotted
key is its path (``link.uart.baud``), and the parameter table of ``tasr-fil params`` is
derived from these declarations (:mod:`hil_bridge.config.table`). A :class:`Config` is built
and validated once by :mod:`hil_bridge.config.loader`; after that the run reads attributes
(``cfg.link.uart.baud``), never keys.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from hil_bridge.config.fields import Choices, Interval, IntRow, Rows, Vector, param, section
from hil_bridge.faults.model import FaultSpec
from hil_bridge.faults.table import FaultTables

CONTROLLERS = ("tds-leso-bsc", "leso-bsc", "bsc")
FIRMWARES = ("float", "fixed", "c", "qemu")
QEMU_MODES = ("realtime",)  # firmware = "qemu": the STM32 image under QEMU, on real time
MODES = ("lockstep", "inprocess", "realtime")
TIMING_CHECKS = ("freshness", "budget", "deadline")
POSITION_LIMIT_M = 1e4  # [m] any coordinate of a pose or path
CAN_MAX_ID = 0x7FF  # 11-bit standard identifiers
CAN_MAX_DLC = 8


@dataclass(frozen=True, slots=True)
class TrajectoryConfig:
    """The reference trajectory the Jetson plans (docs/trajectories.md)."""

    kind: str = param(
        str,
        "spiral",
        "reference trajectory",
        choices=("spiral", "raster", "helix", "waypoints", "hover"),
    )
    radius_m: float = param(float, 2.0, "helix radius", unit="m", minimum=0.05, maximum=1000.0)
    period_s: float = param(
        float, 30.0, "helix period of one turn", unit="s", minimum=1.0, maximum=36000.0
    )
    climb_m_s: float = param(
        float, -0.1, "helix climb rate (negative dives)", unit="m/s", minimum=-1.0, maximum=1.0
    )
    direction: int = param(
        int,
        1,
        "helix turn direction: +1 counter-clockwise, -1 clockwise",
        minimum=-1,
        maximum=1,
    )
    center: tuple[float, float, float] = param(
        tuple,
        (0.0, 0.0, 0.0),
        "helix centre [x, y, z]",
        unit="m",
        shape=Vector(3, "x, y, z", minimum=-POSITION_LIMIT_M, maximum=POSITION_LIMIT_M),
    )
    waypoints: tuple[tuple[float, float, float], ...] = param(
        tuple,
        ((0.0, 0.0, -1.0), (10.0, 0.0, -1.0)),
        "polyline [[x, y, z], ...]",
        unit="m",
        shape=Rows(
            Vector(3, "x, y, z", minimum=-POSITION_LIMIT_M, maximum=POSITION_LIMIT_M),
            min_rows=2,
        ),
    )
    speed_m_s: float = param(
        float, 0.3, "waypoint polyline speed", unit="m/s", minimum=0.01, maximum=1.0
    )
    hold: tuple[float, float, float, float] = param(
        tuple,
        (0.0, 0.0, -1.0, 0.0),
        "hover pose [x, y, z, θ]",
        unit="m, m, m, rad",
        shape=Vector(4, "x, y, z, θ", minimum=-POSITION_LIMIT_M, maximum=POSITION_LIMIT_M),
    )


@dataclass(frozen=True, slots=True)
class InitialConfig:
    """The plant's initial pose (default: the paper's start for the trajectory)."""

    x: float | None = param(float, None, "initial x", unit="m", minimum=-1e4, maximum=1e4)
    y: float | None = param(float, None, "initial y", unit="m", minimum=-1e4, maximum=1e4)
    z: float | None = param(float, None, "initial z (z up)", unit="m", minimum=-1e4, maximum=1e4)
    theta: float | None = param(
        float, None, "initial yaw", unit="rad", minimum=-100.0, maximum=100.0
    )


@dataclass(frozen=True, slots=True)
class PlantConfig:
    """How the plant is integrated."""

    substep_us: int = param(
        int,
        2000,
        "RK4 substep; must divide the 20,000 µs tick",
        unit="µs",
        minimum=50,
        maximum=20000,
    )


@dataclass(frozen=True, slots=True)
class UncertaintyConfig:
    """The plant's coefficients against the controller's nominal model."""

    damping_scale: float = param(
        float,
        1.0,
        "plant damping a1,a2,b1,b2,c1,c2 = nominal × this",
        minimum=0.0,
        maximum=10.0,
    )
    gain_scale: float = param(
        float, 1.0, "plant input gains a3,b3,c3 = nominal × this", minimum=0.1, maximum=10.0
    )
    random_rel: float = param(
        float,
        0.0,
        "each plant coefficient × (1 + U(−rel, rel)), seeded",
        minimum=0.0,
        maximum=0.9,
    )


@dataclass(frozen=True, slots=True)
class DisturbanceConfig:
    """Disturbances beside Eq. 48 (whose amplitude is the top-level ``beta``)."""

    current: tuple[float, float, float] = param(
        tuple,
        (0.0, 0.0, 0.0),
        "constant water current [vx, vy, vz]",
        unit="m/s",
        shape=Vector(3, "vx, vy, vz", minimum=-5.0, maximum=5.0),
    )
    gm_sigma: tuple[float, float, float] = param(
        tuple,
        (0.0, 0.0, 0.0),
        "Gauss–Markov disturbance std [surge, yaw, heave]",
        unit="m/s², rad/s², m/s²",
        shape=Vector(3, "surge, yaw, heave", minimum=0.0, maximum=100.0),
    )
    gm_tau_s: float = param(
        float, 5.0, "Gauss–Markov correlation time", unit="s", minimum=0.01, maximum=3600.0
    )


@dataclass(frozen=True, slots=True)
class SensorsConfig:
    """Periods, noise and resolution of the position fix, IMU yaw and yaw rate, depth and
    DVL.

    A resolution of 0 is an ideal (continuous) sensor. Where a CAN frame carries the reading
    (yaw, yaw rate, depth, DVL), the frame rounds it to its LSB in the modes with links, and
    a non-zero resolution must be a whole multiple of that LSB there (the config refuses
    others, naming the LSB): it then quantizes the reading alike in every mode. The position
    fix travels as float32 (no fixed LSB): any resolution is honoured, float32 rounds it.
    """

    position_period_us: int = param(
        int,
        20000,
        "global position fix period",
        unit="µs",
        minimum=1000,
        maximum=1_000_000,
    )
    position_noise_m: float = param(
        float, 0.0, "position fix noise std", unit="m", minimum=0.0, maximum=10.0
    )
    yaw_noise_rad: float = param(
        float, 0.0, "IMU yaw noise std", unit="rad", minimum=0.0, maximum=1.0
    )
    depth_noise_m: float = param(
        float, 0.0, "pressure-sensor depth noise std", unit="m", minimum=0.0, maximum=10.0
    )
    yaw_quantization_rad: float = param(
        float,
        1e-4,
        "IMU yaw resolution (IMU_YAW.Yaw LSB 1e-4 rad; 0 = continuous)",
        unit="rad",
        minimum=0.0,
        maximum=0.1,
    )
    depth_quantization_m: float = param(
        float,
        1e-4,
        "depth resolution (DEPTH.Depth LSB 1e-4 m; 0 = continuous)",
        unit="m",
        minimum=0.0,
        maximum=1.0,
    )
    position_quantization_m: float = param(
        float,
        0.0,
        "position-fix resolution (0 = continuous)",
        unit="m",
        minimum=0.0,
        maximum=1.0,
    )
    yaw_rate_noise_rad_s: float = param(
        float, 0.0, "IMU yaw-rate noise std", unit="rad/s", minimum=0.0, maximum=1.0
    )
    yaw_rate_quantization_rad_s: float = param(
        float,
        1e-4,
        "IMU yaw-rate resolution (IMU_YAW.YawRate LSB 1e-4 rad/s; 0 = continuous)",
        unit="rad/s",
        minimum=0.0,
        maximum=0.1,
    )
    dvl_period_us: int = param(
        int,
        20000,
        "DVL (surge and heave velocity) sample period",
        unit="µs",
        minimum=1000,
        maximum=1_000_000,
    )
    dvl_noise_m_s: float = param(
        float, 0.0, "DVL velocity noise std (each axis)", unit="m/s", minimum=0.0, maximum=1.0
    )
    dvl_quantization_m_s: float = param(
        float,
        1e-4,
        "DVL velocity resolution (DVL_VEL LSB 1e-4 m/s; 0 = continuous)",
        unit="m/s",
        minimum=0.0,
        maximum=0.1,
    )


@dataclass(frozen=True, slots=True)
class UartConfig:
    """The Jetson ↔ STM32 UART."""

    baud: int = param(
        int,
        115200,
        "Jetson ↔ STM32 UART baud rate (8N1)",
        unit="baud",
        minimum=1200,
        maximum=4_000_000,
    )
    latency_us: int = param(
        int,
        200,
        "UART latency after serialization (DMA, ISR)",
        unit="µs",
        minimum=0,
        maximum=1_000_000,
    )
    jitter_us: int = param(
        int,
        0,
        "UART seeded latency jitter, uniform [0, jitter]",
        unit="µs",
        minimum=0,
        maximum=100_000,
    )
    tx_buffer_bytes: int = param(
        int,
        1024,
        "UART transmit buffer of each end",
        unit="B",
        minimum=16,
        maximum=1_048_576,
    )
    port: str = param(
        str,
        "",
        "real-time mode: '' = a pty pair; a device path such as "
        "/dev/ttyUSB0 for a bench with real boards",
    )


@dataclass(frozen=True, slots=True)
class CanConfig:
    """The STM32 ↔ plant CAN bus."""

    bitrate: int = param(
        int,
        1_000_000,
        "STM32 ↔ plant CAN bit rate",
        unit="bit/s",
        minimum=10_000,
        maximum=1_000_000,
    )
    latency_us: int = param(
        int,
        50,
        "CAN controller latency after end of frame",
        unit="µs",
        minimum=0,
        maximum=1_000_000,
    )
    rx_fifo_frames: int = param(
        int,
        16,
        "software receive queue of each node, filled by its interrupt from the "
        "controller's two 3-frame FIFOs, drained once a tick",
        unit="frames",
        minimum=1,
        maximum=4096,
    )
    interface: str = param(
        str,
        "socketcand",
        "real-time mode CAN transport: socketcand "
        "(a hub on 127.0.0.1, no kernel module needed) or socketcan (a real interface)",
        choices=("socketcand", "socketcan"),
    )
    channel: str = param(str, "can0", "CAN channel name (socketcan: the interface)")
    extra_traffic: tuple[tuple[int, ...], ...] = param(
        tuple,
        (),
        "other traffic on the bus: [[id, dlc, period_us(, start_us)], ...]",
        shape=Rows(
            IntRow(
                ("id", "dlc", "period_us", "start_us"),
                ((0, CAN_MAX_ID), (0, CAN_MAX_DLC), (50, 3_600_000_000), (0, 36_000_000_000)),
                optional=1,
            ),
            max_rows=64,
        ),
        modes=("lockstep",),
    )


@dataclass(frozen=True, slots=True)
class ClockConfig:
    """The session: its real-time start (signing time) and the nodes' persistent storage."""

    start: str = param(
        str,
        "",
        "the session's start: an ISO 8601 date or date-time (UTC unless it says), the "
        "real time the nodes' clocks read at t = 0; '' = 2024-01-01T00:00:00Z "
        "(real-time mode: the wall clock at the run's common start)",
    )
    state_dir: str = param(
        str,
        "",
        "directory of the nodes' persistent storage (signing time): read at boot, written "
        "at least once a minute and at the end; a later run given it is a later session "
        "of the same robot ('' = fresh storage, a first boot; also --state DIR)",
    )


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """How the firmware meets the Jetson and the plant."""

    ideal: bool = param(bool, False, "ideal links: unlimited bandwidth, zero latency")
    uart: UartConfig = section(UartConfig)
    can: CanConfig = section(CanConfig)
    telemetry: str = param(
        str,
        "default",
        "STM32 → Jetson telemetry rate profile",
        choices=("default", "full"),
    )
    signing: bool = param(bool, True, "MAVLink 2 signing of state-changing messages")
    signing_key: str = param(
        str,
        "",
        "signing key as 64 hex digits ('' = the published development key)",
    )
    stm32_phase_us: int = param(
        int,
        5000,
        "STM32 tick offset after the sensor instant, so the position fix of t_k (the "
        "Jetson's first frame: 4.1 ms at 115200 baud) and the IMU and depth frames have arrived",
        unit="µs",
        minimum=0,
        maximum=19_000,
    )


@dataclass(frozen=True, slots=True)
class RealtimeConfig:
    """How the real-time mode paces the firmware against the world."""

    stm32_phase: str = param(
        str,
        "auto",
        "the firmware's tick offset after the world's: auto = measured in the run (the "
        "world's tick p95 over its ticks 10-109 plus 1 ms, with firmware = qemu plus "
        "realtime.qemu_input_us), so the fix and sensor frames of t_k have arrived; "
        "fixed = link.stm32_phase_us",
        choices=("auto", "fixed"),
        modes=("realtime",),
    )
    qemu_input_us: int = param(
        int,
        5000,
        "with firmware = qemu and the auto phase: the time the image takes in a tick's "
        "input, added to the phase (QEMU's USART model hands the core one byte per turn of "
        "its main loop, ~44 µs, and the Jetson sends ~120 B a tick)",
        unit="µs",
        minimum=0,
        maximum=15_000,
        modes=("realtime",),
    )


@dataclass(frozen=True, slots=True)
class TimingConfig:
    """Which timing checks fail the run."""

    fatal: tuple[str, ...] = param(
        tuple,
        (),
        "timing checks that fail the run (non-zero exit): any of 'freshness', 'budget', 'deadline'",
        shape=Choices(TIMING_CHECKS),
    )


@dataclass(frozen=True, slots=True)
class FaultsConfig:
    """The first fault options, kept as aliases of catalogue entries (``fault`` tables)."""

    can_drop_probability: float = param(
        float,
        0.0,
        "each sensor/actuator CAN frame lost with this probability (seeded)",
        minimum=0.0,
        maximum=1.0,
        modes=("lockstep",),
    )
    can_corrupt_probability: float = param(
        float,
        0.0,
        "each sensor/actuator CAN frame has a payload byte flipped with this probability (seeded)",
        minimum=0.0,
        maximum=1.0,
        modes=("lockstep",),
    )
    uart_outage: tuple[float, ...] = param(
        tuple,
        (),
        "[start_s, end_s]: the Jetson's UART goes silent",
        unit="s",
        shape=Interval(0.0, 36000.0, "s"),
        modes=("lockstep",),
    )
    stop_after_s: float | None = param(
        float,
        None,
        "abort the run at this simulated time (crash rehearsal: the recording must stay readable)",
        unit="s",
        minimum=0.0,
        maximum=36000.0,
        modes=("lockstep",),
    )


@dataclass(frozen=True, slots=True)
class GcsConfig:
    """The ground-station endpoint."""

    url: str = param(
        str,
        "",
        "MAVLink endpoint for a ground station: udpout:127.0.0.1:14550, "
        "udpin:127.0.0.1:PORT or tcpin:127.0.0.1:PORT ('' = none)",
    )


@dataclass(frozen=True, slots=True)
class OutputConfig:
    """What the run writes."""

    mcap: bool = param(bool, True, "write the MCAP recording (and the tlog and candump logs)")
    figures: bool = param(bool, True, "write PNG figures")
    timeseries: str = param(str, "npz", "time-series file format", choices=("npz", "csv"))


@dataclass(frozen=True, slots=True)
class Config:
    """A validated scenario: every section typed, built once by the loader.

    ``source`` says where it came from (a built-in name or a file path); it is not a
    parameter.
    """

    name: str = param(
        str,
        "custom",
        "scenario name (a slug: letters, digits, . _ -), used in reports and as the "
        "default output folder",
    )
    description: str = param(str, "", "one line on what the scenario shows")
    controller: str = param(str, "tds-leso-bsc", "control law", choices=CONTROLLERS)
    firmware: str = param(
        str,
        "fixed",
        "control-law implementation: float64 golden model, the fixed-point STM32 firmware, "
        "or its C build (firmware_c/, native, bit-exact with fixed); qemu: the C build's "
        "STM32F405 image under qemu-system-arm (realtime mode only)",
        choices=FIRMWARES,
    )
    actuators: str = param(
        str,
        "ideal",
        "ideal: the saturated τ acts on the plant directly (the "
        "paper's tables); full: allocation → PWM → thrusters and servos → τ = B(γ)F",
        choices=("ideal", "full"),
    )
    beta: float = param(
        float,
        1.0,
        "amplitude β of the Eq. 48 disturbance (acceleration units)",
        unit="m/s²",
        minimum=0.0,
        maximum=20.0,
    )
    duration_s: float | None = param(
        float,
        None,
        "run length; default: the trajectory's (spiral 100 s, raster 220 s)",
        unit="s",
        minimum=0.02,
        maximum=36000.0,
    )
    seed: int = param(
        int, 0, "seed of every random process in the run", minimum=0, maximum=2**63 - 1
    )
    settle_s: float = param(
        float,
        20.0,
        "start of the 'settled' RMS window; a value set must lie inside the run (with "
        "the default, a run shorter than 20 s has no settled window)",
        unit="s",
        minimum=0.0,
        maximum=36000.0,
    )
    trajectory: TrajectoryConfig = section(TrajectoryConfig)
    initial: InitialConfig = section(InitialConfig)
    plant: PlantConfig = section(PlantConfig)
    uncertainty: UncertaintyConfig = section(UncertaintyConfig)
    disturbance: DisturbanceConfig = section(DisturbanceConfig)
    sensors: SensorsConfig = section(SensorsConfig)
    mode: str = param(
        str,
        "lockstep",
        "lockstep: firmware-in-the-loop over emulated UART and CAN in "
        "virtual time; inprocess: the firmware's HAL bound in-process (no links); realtime: "
        "firmware and plant in separate processes, paced by the wall clock",
        choices=MODES,
    )
    link: LinkConfig = section(LinkConfig)
    clock: ClockConfig = section(ClockConfig)
    realtime: RealtimeConfig = section(RealtimeConfig)
    timing: TimingConfig = section(TimingConfig)
    faults: FaultsConfig = section(FaultsConfig)
    fault: tuple[FaultSpec, ...] = param(
        tuple,
        (),
        "faults injected on the emulator's side: [[fault]] tables (or --fault "
        "TARGET:KIND@START[+DURATION][,k=v...]); catalogue: `tasr-fil faults --list`",
        shape=FaultTables(),
    )
    gcs: GcsConfig = section(GcsConfig)
    output: OutputConfig = section(OutputConfig)
    source: str = field(default="", compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The flat ``{dotted key: value}`` mapping (summary.json's ``parameters``)."""
        from hil_bridge.config.table import flatten  # noqa: PLC0415  # the table imports this

        flat: dict[str, Any] = dict(flatten(self))
        flat["fault"] = [f.as_table() for f in self.fault]  # the tables, as a file has them
        return flat

    def with_overrides(self, overrides: Iterable[str]) -> Config:
        """A copy with ``--set key=value`` overrides applied (validated)."""
        from hil_bridge.config.loader import with_overrides  # noqa: PLC0415

        return with_overrides(self, overrides)

    def with_faults(self, shorthands: Iterable[str]) -> Config:
        """A copy with ``--fault TARGET:KIND@START...`` faults appended (validated)."""
        from hil_bridge.config.loader import with_faults  # noqa: PLC0415

        return with_faults(self, shorthands)
