"""Scenario parameters declared with metadata (type, default, range, unit, description).

As PX4's ``*_params.yaml``: every key a scenario file or ``--set`` may name is declared
here once; loading refuses an unknown key, a wrong type or an out-of-range value with the
key, the value and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

ParamValue = bool | int | float | str | list[Any]


@dataclass(frozen=True, slots=True)
class Param:
    """One declared scenario parameter."""

    key: str  # dotted key, e.g. "plant.substep_us"
    kind: type  # bool, int, float, str or list
    default: ParamValue | None  # None: derived at run time (e.g. duration from trajectory)
    description: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()

    def allowed(self) -> str:
        """Human-readable statement of the allowed values."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        name = {
            bool: "true or false",
            int: "an integer",
            float: "a number",
            str: "a string",
            list: "a list",
        }[self.kind]
        lo = "" if self.minimum is None else f" >= {self.minimum:g}"
        hi = "" if self.maximum is None else f" <= {self.maximum:g}"
        rng = f"{lo}{' and' if lo and hi else ''}{hi}"
        unit = f" [{self.unit}]" if self.unit else ""
        return f"{name}{rng}{unit}"


_P = Param
PARAMS: tuple[Param, ...] = (
    _P("name", str, "custom", "scenario name, used in reports"),
    _P("description", str, "", "one line on what the scenario shows"),
    _P(
        "controller",
        str,
        "tds-leso-bsc",
        "control law",
        choices=("tds-leso-bsc", "leso-bsc", "bsc"),
    ),
    _P(
        "firmware",
        str,
        "fixed",
        "control-law implementation: float64 golden model or the fixed-point STM32 firmware",
        choices=("float", "fixed"),
    ),
    _P(
        "actuators",
        str,
        "ideal",
        "ideal: the saturated τ acts on the plant directly (the "
        "paper's tables); full: allocation → PWM → thrusters and servos → τ = B(γ)F",
        choices=("ideal", "full"),
    ),
    _P(
        "beta",
        float,
        1.0,
        "amplitude β of the Eq. 48 disturbance (acceleration units)",
        unit="m/s²",
        minimum=0.0,
        maximum=20.0,
    ),
    _P(
        "duration_s",
        float,
        None,
        "run length; default: the trajectory's (spiral 100 s, raster 220 s)",
        unit="s",
        minimum=0.02,
        maximum=36000.0,
    ),
    _P("seed", int, 0, "seed of every random process in the run", minimum=0, maximum=2**63 - 1),
    _P(
        "settle_s",
        float,
        20.0,
        "start of the 'settled' RMS window",
        unit="s",
        minimum=0.0,
        maximum=36000.0,
    ),
    # trajectory
    _P(
        "trajectory.kind",
        str,
        "spiral",
        "reference trajectory",
        choices=("spiral", "raster", "helix", "waypoints", "hover"),
    ),
    _P("trajectory.radius_m", float, 2.0, "helix radius", unit="m", minimum=0.05, maximum=1000.0),
    _P(
        "trajectory.period_s",
        float,
        30.0,
        "helix period of one turn",
        unit="s",
        minimum=1.0,
        maximum=36000.0,
    ),
    _P(
        "trajectory.climb_m_s",
        float,
        -0.1,
        "helix climb rate (negative dives)",
        unit="m/s",
        minimum=-1.0,
        maximum=1.0,
    ),
    _P(
        "trajectory.direction",
        int,
        1,
        "helix turn direction: +1 counter-clockwise, -1 clockwise",
        minimum=-1,
        maximum=1,
    ),
    _P("trajectory.center", list, [0.0, 0.0, 0.0], "helix centre [x, y, z]", unit="m"),
    _P(
        "trajectory.waypoints",
        list,
        [[0.0, 0.0, -1.0], [10.0, 0.0, -1.0]],
        "polyline [[x, y, z], ...]",
        unit="m",
    ),
    _P(
        "trajectory.speed_m_s",
        float,
        0.3,
        "waypoint polyline speed",
        unit="m/s",
        minimum=0.01,
        maximum=1.0,
    ),
    _P(
        "trajectory.hold",
        list,
        [0.0, 0.0, -1.0, 0.0],
        "hover pose [x, y, z, θ]",
        unit="m, m, m, rad",
    ),
    # initial state of the plant (default: the paper's start for the trajectory)
    _P("initial.x", float, None, "initial x", unit="m", minimum=-1e4, maximum=1e4),
    _P("initial.y", float, None, "initial y", unit="m", minimum=-1e4, maximum=1e4),
    _P("initial.z", float, None, "initial z (z up)", unit="m", minimum=-1e4, maximum=1e4),
    _P("initial.theta", float, None, "initial yaw", unit="rad", minimum=-100.0, maximum=100.0),
    # plant
    _P(
        "plant.substep_us",
        int,
        2000,
        "RK4 substep; must divide the 20,000 µs tick",
        unit="µs",
        minimum=50,
        maximum=20000,
    ),
    _P(
        "uncertainty.damping_scale",
        float,
        1.0,
        "plant damping a1,a2,b1,b2,c1,c2 = nominal × this",
        minimum=0.0,
        maximum=10.0,
    ),
    _P(
        "uncertainty.gain_scale",
        float,
        1.0,
        "plant input gains a3,b3,c3 = nominal × this",
        minimum=0.1,
        maximum=10.0,
    ),
    _P(
        "uncertainty.random_rel",
        float,
        0.0,
        "each plant coefficient × (1 + U(−rel, rel)), seeded",
        minimum=0.0,
        maximum=0.9,
    ),
    _P(
        "disturbance.current",
        list,
        [0.0, 0.0, 0.0],
        "constant water current [vx, vy, vz]",
        unit="m/s",
    ),
    _P(
        "disturbance.gm_sigma",
        list,
        [0.0, 0.0, 0.0],
        "Gauss–Markov disturbance std [surge, yaw, heave]",
        unit="m/s², rad/s², m/s²",
    ),
    _P(
        "disturbance.gm_tau_s",
        float,
        5.0,
        "Gauss–Markov correlation time",
        unit="s",
        minimum=0.01,
        maximum=3600.0,
    ),
    # sensors
    _P(
        "sensors.position_period_us",
        int,
        20000,
        "global position fix period",
        unit="µs",
        minimum=1000,
        maximum=1_000_000,
    ),
    _P(
        "sensors.position_noise_m",
        float,
        0.0,
        "position fix noise std",
        unit="m",
        minimum=0.0,
        maximum=10.0,
    ),
    _P(
        "sensors.yaw_noise_rad",
        float,
        0.0,
        "IMU yaw noise std",
        unit="rad",
        minimum=0.0,
        maximum=1.0,
    ),
    _P(
        "sensors.depth_noise_m",
        float,
        0.0,
        "pressure-sensor depth noise std",
        unit="m",
        minimum=0.0,
        maximum=10.0,
    ),
    _P(
        "sensors.yaw_quantization_rad",
        float,
        1e-4,
        "IMU yaw resolution (the CAN frame's 1e-4 rad LSB; 0 = continuous)",
        unit="rad",
        minimum=0.0,
        maximum=0.1,
    ),
    _P(
        "sensors.depth_quantization_m",
        float,
        1e-3,
        "depth resolution (the CAN frame's 1 mm LSB; 0 = continuous)",
        unit="m",
        minimum=0.0,
        maximum=1.0,
    ),
    _P(
        "sensors.position_quantization_m",
        float,
        0.0,
        "position-fix resolution (0 = continuous)",
        unit="m",
        minimum=0.0,
        maximum=1.0,
    ),
    # how the firmware meets the plant
    _P(
        "mode",
        str,
        "lockstep",
        "lockstep: firmware-in-the-loop over emulated UART and CAN in "
        "virtual time; inprocess: the firmware's HAL bound in-process (no links); realtime: "
        "firmware and plant in separate processes, paced by the wall clock",
        choices=("lockstep", "inprocess", "realtime"),
    ),
    # links
    _P("link.ideal", bool, False, "ideal links: unlimited bandwidth, zero latency"),
    _P(
        "link.uart.baud",
        int,
        115200,
        "Jetson ↔ STM32 UART baud rate (8N1)",
        unit="baud",
        minimum=1200,
        maximum=4_000_000,
    ),
    _P(
        "link.uart.latency_us",
        int,
        200,
        "UART latency after serialization (DMA, ISR)",
        unit="µs",
        minimum=0,
        maximum=1_000_000,
    ),
    _P(
        "link.uart.jitter_us",
        int,
        0,
        "UART seeded latency jitter, uniform [0, jitter]",
        unit="µs",
        minimum=0,
        maximum=100_000,
    ),
    _P(
        "link.uart.tx_buffer_bytes",
        int,
        1024,
        "UART transmit buffer of each end",
        unit="B",
        minimum=16,
        maximum=1_048_576,
    ),
    _P(
        "link.uart.port",
        str,
        "",
        "real-time mode: '' = a pty pair; a device path such as "
        "/dev/ttyUSB0 for a bench with real boards",
    ),
    _P(
        "link.can.bitrate",
        int,
        1_000_000,
        "STM32 ↔ plant CAN bit rate",
        unit="bit/s",
        minimum=10_000,
        maximum=1_000_000,
    ),
    _P(
        "link.can.latency_us",
        int,
        50,
        "CAN controller latency after end of frame",
        unit="µs",
        minimum=0,
        maximum=1_000_000,
    ),
    _P(
        "link.can.rx_fifo_frames",
        int,
        16,
        "receive FIFO depth of each node",
        unit="frames",
        minimum=1,
        maximum=4096,
    ),
    _P(
        "link.can.interface",
        str,
        "socketcand",
        "real-time mode CAN transport: socketcand "
        "(a hub on 127.0.0.1, no kernel module needed) or socketcan (a real interface)",
        choices=("socketcand", "socketcan"),
    ),
    _P("link.can.channel", str, "can0", "CAN channel name (socketcan: the interface)"),
    _P(
        "link.can.extra_traffic",
        list,
        [],
        "other traffic on the bus: [[id, dlc, period_us(, start_us)], ...]",
    ),
    _P(
        "link.telemetry",
        str,
        "default",
        "STM32 → Jetson telemetry rate profile",
        choices=("default", "full"),
    ),
    _P("link.signing", bool, True, "MAVLink 2 signing of state-changing messages"),
    _P(
        "link.signing_key",
        str,
        "",
        "signing key as 64 hex digits ('' = the published development key)",
    ),
    _P(
        "link.stm32_phase_us",
        int,
        1000,
        "STM32 tick offset after the sensor instant, so the "
        "newest IMU and depth frames have arrived",
        unit="µs",
        minimum=0,
        maximum=19_000,
    ),
    # timing checks
    _P(
        "timing.fatal",
        list,
        [],
        "timing checks that fail the run (non-zero exit): any of 'freshness', 'budget', 'deadline'",
    ),
    # faults
    _P(
        "faults.can_drop_probability",
        float,
        0.0,
        "each sensor/actuator CAN frame lost with this probability (seeded)",
        minimum=0.0,
        maximum=1.0,
    ),
    _P(
        "faults.can_corrupt_probability",
        float,
        0.0,
        "each sensor/actuator CAN frame has a payload byte flipped with this probability (seeded)",
        minimum=0.0,
        maximum=1.0,
    ),
    _P("faults.uart_outage", list, [], "[start_s, end_s]: the Jetson's UART goes silent"),
    _P(
        "faults.stop_after_s",
        float,
        None,
        "abort the run at this simulated time (crash rehearsal: the recording must stay readable)",
        unit="s",
        minimum=0.0,
        maximum=36000.0,
    ),
    # ground station
    _P(
        "gcs.url",
        str,
        "",
        "MAVLink endpoint for a ground station: udpout:127.0.0.1:14550, "
        "udpin:127.0.0.1:PORT or tcpin:127.0.0.1:PORT ('' = none)",
    ),
    # output
    _P("output.mcap", bool, True, "write the MCAP recording (and the tlog and candump logs)"),
    _P("output.figures", bool, True, "write PNG figures"),
    _P("output.timeseries", str, "npz", "time-series file format", choices=("npz", "csv")),
)

PARAMS_BY_KEY: dict[str, Param] = {p.key: p for p in PARAMS}
