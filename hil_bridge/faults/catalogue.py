"""The fault catalogue: every target × kind the emulator can inject, in one table.

PX4's failure injection (``failure <component> <type>``, MAV_CMD_INJECT_FAILURE) crosses
components with off, stuck, garbage, wrong, slow, delayed and intermittent; ArduPilot's
SITL adds noise, drift, glitches and lag per sensor (SIM_GPS_*, SIM_BARO_*, SIM_MAG_*),
engine failure and wind. This catalogue crosses the robot's own components with that
taxonomy and goes beyond it: bias, drift, jumps and NaN on each sensor, jets and servos,
the UART and the CAN bus (loss, corruption, bus-off, babbling, spoofing, replay), the
nodes (Jetson crash, restart and clock, STM32 brown-out and tick overrun), and the
environment (impulse, current, a plant change mid-run).

Each :class:`~hil_bridge.faults.model.Entry` declares its parameters (defaults, ranges,
units), the injector that applies it on the emulator's side, the modes it works in, its
MAV_CMD_INJECT_FAILURE unit and type, and the firmware's documented reaction: the state it
leaves the firmware in and the check that detects it, or what error it causes when the
sensor suite cannot see it. ``tasr-fil faults --list`` prints this table; docs/faults.md
is generated from it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace

from hil_bridge.faults.model import Entry, FaultParam, FaultValue, Reaction

# MAVLink common FAILURE_UNIT and FAILURE_TYPE values (checked against pymavlink's dialect
# by the tests; written out so the catalogue imports nothing heavy).
UNIT_GYRO, UNIT_MAG, UNIT_BARO, UNIT_GPS = 0, 2, 3, 4
UNIT_MOTOR, UNIT_SERVO, UNIT_MAVLINK = 101, 102, 105
TYPE_OK, TYPE_OFF, TYPE_STUCK, TYPE_GARBAGE, TYPE_WRONG = 0, 1, 2, 3, 4
TYPE_SLOW, TYPE_DELAYED, TYPE_INTERMITTENT = 5, 6, 7

BOTH = ("lockstep", "realtime")  # world-side faults: the real-time world process has them
LOCKSTEP = ("lockstep",)
FULL = (("actuators", "full"),)  # jets and servos exist in the full actuator chain only

SENSOR_IDS = (0x110, 0x120)  # IMU_YAW, DEPTH
# sensors (IMU, depth, DVL) + PWM + τ
FAULTED_IDS = (0x110, 0x120, 0x130, 0x200, 0x201, 0x202, 0x203, 0x204, 0x205)

# Detection latency bound of a fault that compromises tracking [s] (the 0.5 s)
TRACKING_LATENCY_S = 0.5


def _p(name: str, kind: type, default: object, description: str, **kw: object) -> FaultParam:
    return FaultParam(name, kind, default, description, **kw)  # type: ignore[arg-type]


def _detected(
    state: str,
    checks: str | tuple[str, ...],
    subjects: str | tuple[str, ...],
    within_s: float | None = None,
) -> Reaction:
    """Detected by ``checks`` (the first the expected one), naming one of ``subjects``."""
    return Reaction(state, _names(checks), _names(subjects), within_s)


def _names(v: str | tuple[str, ...]) -> tuple[str, ...]:
    return (v,) if isinstance(v, str) else v


def _compromising(
    state: str, checks: str | tuple[str, ...], subjects: str | tuple[str, ...]
) -> Reaction:
    """A fault that compromises tracking: detected within the issue's 0.5 s."""
    return _detected(state, checks, subjects, TRACKING_LATENCY_S)


def _random(
    state: str, checks: tuple[str, ...], subjects: tuple[str, ...], effect: str
) -> Reaction:
    """A random fault the checks see only when it hits certain frames."""
    return Reaction(state, checks, subjects, None, effect, optional=True)


def _undetected(effect: str, *subjects: str, state: str = "TRACKING") -> Reaction:
    return Reaction(state, (), subjects, None, effect)


# --- sensors: the position fix, the IMU yaw, the depth and the DVL -----------------------------


@dataclass(frozen=True, slots=True)
class _Sensor:
    """One sensor's row of the catalogue: its defaults in its unit and its reactions."""

    target: str
    subject: str  # what a detection of it names
    unit: str
    mav_unit: int | None  # its FAILURE_UNIT (None: MAVLink has none for it)
    what: str
    reactions: dict[str, Reaction]  # by kind (an undetectable one is attributed by subject)
    noise_std: float
    bias: FaultValue
    drift: FaultValue
    jump: FaultValue
    nan_how: str
    slow_factor: int  # 50 Hz / factor: a reading gap past the input's lost limit
    limit: float = 100.0  # [unit] of offsets and rates

    def reaction(self, kind: str) -> Reaction:
        r = self.reactions[kind]
        return r if r.subjects else replace(r, subjects=(self.subject,))


def _sensor_entries(s: _Sensor) -> list[Entry]:
    """The ten kinds every sensor has: off, stuck, noise, bias, drift, jump, slow, delayed,
    intermittent, NaN/Inf."""
    u, lim, t, unit = s.unit, s.limit, s.target, s.mav_unit
    vec = {"length": 2} if isinstance(s.bias, tuple) else {}  # the fix [x, y], the DVL [u, w]
    kind_of: type = tuple if vec else float
    inj = "injectors.SensorFault"

    def m(failure_type: int) -> tuple[int, int] | None:
        return None if unit is None else (unit, failure_type)

    return [
        Entry(t, "off", f"{s.what} stops: no readings", s.reaction("off"), inj, (), BOTH,
              mavlink=m(TYPE_OFF), px4="off"),
        Entry(t, "stuck", f"{s.what} frozen at its value at start_s (fresh timestamps)",
              s.reaction("stuck"), inj, (), BOTH, mavlink=m(TYPE_STUCK), px4="stuck"),
        Entry(t, "noise", f"{s.what} with added white Gaussian noise (seeded)",
              s.reaction("noise"), inj,
              (_p("std", float, s.noise_std, "noise standard deviation", unit=u, minimum=0.0,
                  maximum=lim),), BOTH),
        Entry(t, "bias", f"{s.what} offset by a small constant", s.reaction("bias"), inj,
              (_p("offset", kind_of, s.bias, "constant offset", unit=u, minimum=-lim,
                  maximum=lim, **vec),), BOTH, px4="wrong"),
        Entry(t, "drift", f"{s.what} offset growing linearly from start_s",
              s.reaction("drift"), inj,
              (_p("rate", kind_of, s.drift, "offset growth rate", unit=f"{u}/s", minimum=-lim,
                  maximum=lim, **vec),), BOTH),
        Entry(t, "jump", f"{s.what} steps by a large offset at start_s", s.reaction("jump"),
              inj, (_p("offset", kind_of, s.jump, "step", unit=u, minimum=-lim, maximum=lim,
                       **vec),), BOTH, mavlink=m(TYPE_WRONG), px4="wrong"),
        Entry(t, "slow", f"{s.what} updates at a fraction of its rate", s.reaction("slow"),
              inj, (_p("factor", int, s.slow_factor, "only every factor-th reading is sent",
                       minimum=2, maximum=1000),), BOTH, mavlink=m(TYPE_SLOW), px4="slow"),
        Entry(t, "delayed", f"{s.what} delivered late (the reading keeps its sample time)",
              s.reaction("delayed"), inj,
              (_p("delay_s", float, 0.1, "extra delivery delay", unit="s", minimum=0.0,
                  maximum=10.0),), BOTH, mavlink=m(TYPE_DELAYED), px4="delayed"),
        Entry(t, "intermittent", f"{s.what} readings lost at random (seeded)",
              s.reaction("intermittent"), inj,
              (_p("probability", float, 0.5, "each reading lost with this probability",
                  minimum=0.0, maximum=1.0),), BOTH, mavlink=m(TYPE_INTERMITTENT),
              px4="intermittent"),
        Entry(t, "nan", f"{s.what} reads NaN or ±Inf ({s.nan_how})", s.reaction("nan"),
              "injectors.FixGarbage" if t == "fix" else inj,
              (_p("value", str, "nan", "what the reading becomes",
                  choices=("nan", "inf", "-inf")),), BOTH, mavlink=m(TYPE_GARBAGE),
              px4="garbage"),
    ]  # fmt: skip


_FIX = _Sensor(
    "fix", "fix", "m", UNIT_GPS, "the position fix",
    {
        "off": _detected("DEGRADED", "stale", "fix"),
        "stuck": _compromising("DEGRADED", ("stuck", "innovation"), "fix"),
        "noise": _undetected("0.05 m of noise on x, y (inside the gates): the loops chase it"),
        "bias": _undetected("a constant 5 cm error in x: the robot tracks the offset path"),
        "drift": _undetected("an error growing at 5 cm/s: the robot follows the drift"),
        "jump": _compromising("DEGRADED", ("rate", "innovation"), "fix"),
        "slow": _detected("DEGRADED", "stale", "fix"),
        "delayed": _detected("TRACKING", "stale", "fix"),
        "intermittent": _detected("TRACKING", "stale", "fix"),
        "nan": _compromising("DEGRADED", "nan", "fix"),
    },
    noise_std=0.05, bias=(0.05, 0.0), drift=(0.05, 0.0), jump=(1.0, 0.0),
    nan_how="VISION_POSITION_ESTIMATE carries it", slow_factor=30,  # 0.6 s > its 0.5 s
)  # fmt: skip
_YAW = _Sensor(
    "imu.yaw", "yaw", "rad", UNIT_MAG, "the IMU yaw",
    {
        "off": _detected("DEGRADED", "stale", "yaw"),
        "stuck": _compromising("DEGRADED", "stuck", "yaw"),
        "noise": _detected("DEGRADED", ("innovation", "rate"), "yaw"),
        "bias": _undetected("a constant 0.05 rad heading error: the path is rotated"),
        "drift": _undetected("a heading error growing at 0.05 rad/s"),
        "jump": _compromising("DEGRADED", ("rate", "innovation"), "yaw"),
        "slow": _detected("DEGRADED", "stale", "yaw"),
        "delayed": _detected("TRACKING", "stale", "yaw"),
        "intermittent": _detected("TRACKING", "stale", "yaw"),
        "nan": _compromising("DEGRADED", "nan", "yaw"),
    },
    noise_std=0.05, bias=0.05, drift=0.05, jump=1.0, limit=3.2,
    nan_how="the IMU node sends its invalid marker and flags a sensor fault",
    slow_factor=12,  # 0.24 s > its 0.2 s lost limit
)  # fmt: skip
_DEPTH = _Sensor(
    "depth", "depth", "m", UNIT_BARO, "the depth",
    {
        "off": _detected("DEGRADED", "stale", "depth"),
        "stuck": _compromising("DEGRADED", "stuck", "depth"),
        "noise": _detected("DEGRADED", ("innovation", "rate"), "depth"),
        "bias": _undetected("a constant 5 cm depth error (inside the cross-check's 0.3 m)"),
        "drift": _undetected("a depth error growing at 2 cm/s"),
        "jump": _compromising("DEGRADED", ("rate", "innovation"), "depth"),
        "slow": _detected("DEGRADED", "stale", "depth"),
        "delayed": _detected("TRACKING", "stale", "depth"),
        "intermittent": _detected("TRACKING", "stale", "depth"),
        "nan": _compromising("DEGRADED", "nan", "depth"),
    },
    noise_std=0.05, bias=0.05, drift=0.02, jump=0.5,
    nan_how="the depth node sends its invalid marker and flags a sensor fault",
    slow_factor=12,  # 0.24 s > its 0.2 s lost limit
)  # fmt: skip
# The DVL feeds the BSC baseline only: with the LESO laws (the catalogue's spiral) every DVL
# fault is counted and flagged while tracking goes on; BSC fails safe once it is lost.
_UNUSED = "the LESO laws do not read the DVL (the BSC baseline fails safe once it is lost)"
_DVL = _Sensor(
    "dvl", "velocity", "m/s", None, "the DVL velocity",
    {
        "off": _detected("TRACKING", "stale", "velocity"),
        "stuck": Reaction(
            "TRACKING", ("rate",), ("velocity",), None,
            "a constant velocity is what cruising reads: seen only when the frozen value "
            f"jumps back by more than the rate check allows; {_UNUSED}", optional=True,
        ),
        "noise": _undetected(f"0.05 m/s of noise passes the rate check; {_UNUSED}"),
        "bias": _undetected(f"a constant 0.05 m/s surge error; {_UNUSED}"),
        "drift": _undetected(f"a surge error growing at 0.05 m/s²; {_UNUSED}"),
        "jump": Reaction("TRACKING", ("rate",), ("velocity",), None, _UNUSED),
        "slow": Reaction("TRACKING", ("stale",), ("velocity",), None, _UNUSED),
        "delayed": _detected("TRACKING", "stale", "velocity"),
        "intermittent": _detected("TRACKING", "stale", "velocity"),
        "nan": Reaction("TRACKING", ("nan",), ("velocity",), None, _UNUSED),
    },
    noise_std=0.05, bias=(0.05, 0.0), drift=(0.05, 0.0), jump=(1.0, 0.0), limit=3.0,
    nan_how="the DVL node sends its invalid marker and flags a sensor fault",
    slow_factor=12,  # 0.24 s > its 0.2 s lost limit
)  # fmt: skip

# --- actuators ---------------------------------------------------------------------------------

_JET = _p("index", int, 1, "which water jet (ESC channel index − 1)", minimum=1, maximum=4)
_ACTUATORS = [
    Entry(
        "act.jet", "off", "one water jet dead (its ESC gets no pulse: no thrust)",
        _undetected("the other three jets and the LESO absorb it: a surge/yaw transient", "act"),
        "injectors.ActuatorFault", (_JET,), BOTH, requires=FULL,
        mavlink=(UNIT_MOTOR, TYPE_OFF), px4="off",
    ),
    Entry(
        "act.jet", "weak", "one water jet gives a fraction of the commanded thrust",
        _undetected("less thrust on one jet: the LESO takes it as a disturbance", "act"),
        "injectors.ActuatorFault",
        (_JET, _p("factor", float, 0.5, "thrust fraction delivered", minimum=0.0, maximum=1.0)),
        BOTH, requires=FULL, mavlink=(UNIT_MOTOR, TYPE_WRONG), px4="wrong",
    ),
    Entry(
        "act.servo", "stuck", "one ankle servo stuck at its angle at start_s",
        _undetected("the jet's tilt γ is frozen: heave and surge authority are coupled", "act"),
        "injectors.ActuatorFault",
        (_p("index", int, 1, "which ankle servo (γ index)", minimum=1, maximum=4),),
        BOTH, requires=FULL, mavlink=(UNIT_SERVO, TYPE_STUCK), px4="stuck",
    ),
    Entry(
        "act.node", "off", "the actuator node dies: no PWM out, no frames in, no heartbeat",
        _compromising("FAILSAFE", "heartbeat", "act"),
        "injectors.ActuatorNodeDead", (), BOTH, px4="off",
    ),
]  # fmt: skip

# --- links: the UART and the CAN bus -----------------------------------------------------------

_UART_SUBJECTS = ("reference", "fix", "jetson")
_CAN_SUBJECTS = ("yaw", "depth", "act", "imu", "depth_node", "velocity", "dvl_node")

_PROBABILITY = _p("probability", float, 0.01, "each frame hit with this probability",
                  minimum=0.0, maximum=1.0)  # fmt: skip
_IDS = _p("ids", tuple, FAULTED_IDS, "the CAN identifiers it hits", minimum=0, maximum=0x7FF,
          integers=True)  # fmt: skip
_LINKS = [
    Entry(
        "uart.jetson", "off", "the Jetson's UART goes silent both ways (cable cut)",
        _detected("FAILSAFE", "stale", ("reference", "fix")),
        "injectors.UartFault", (), BOTH, mavlink=(UNIT_MAVLINK, TYPE_OFF), px4="off",
    ),
    Entry(
        "uart.jetson", "loss", "bytes from the Jetson lost at random (seeded)",
        _random("TRACKING", ("auth", "stale"), _UART_SUBJECTS,
                "a frame with a lost byte fails its CRC (dropped, counted); one whose "
                "signature lost it fails authentication"),
        "injectors.UartFault",
        (_p("probability", float, 0.001, "each byte lost with this probability",
            minimum=0.0, maximum=1.0),),
        BOTH, mavlink=(UNIT_MAVLINK, TYPE_INTERMITTENT), px4="intermittent",
    ),
    Entry(
        "uart.jetson", "bit_errors", "bit errors on the Jetson → STM32 line (seeded)",
        _random("TRACKING", ("auth", "stale"), _UART_SUBJECTS,
                "a frame with a flipped bit fails its CRC (dropped, counted); one flipped in "
                "its signature fails authentication"),
        "injectors.UartFault",
        (_p("ber", float, 1e-4, "bit error rate: each bit flipped with this probability",
            minimum=0.0, maximum=1.0),),
        BOTH, mavlink=(UNIT_MAVLINK, TYPE_GARBAGE), px4="garbage",
    ),
    Entry(
        "uart.jetson", "burst", "a noise burst: every byte from the Jetson garbled",
        _detected("TRACKING", "stale", ("reference", "fix")),
        "injectors.UartFault", (), BOTH, test_duration_s=0.1, px4="garbage",
    ),
    Entry(
        "uart.jetson", "replay", "frames of a recorded run (its .tlog) replayed into the UART",
        _detected("TRACKING", "replay", ("reference", "fix", "jetson")),
        "injectors.UartFault",
        (_p("file", str, None, "the run.tlog to replay (the Jetson's frames in it)"),
         _p("offset_s", float, 0.0, "where in the recording to start", unit="s",
            minimum=0.0, maximum=36000.0)),
        BOTH, px4="",
    ),
    Entry(
        "can.bus", "drop", "sensor and actuator frames lost on the bus (seeded)",
        _random("TRACKING", ("auth", "stale"), _CAN_SUBJECTS,
                "a lost sensor frame is a counter jump (counted); a lost PWM frame or MAC "
                "leaves the actuator node a command it cannot authenticate"),
        "injectors.CanBusFault", (_PROBABILITY, _IDS), LOCKSTEP, px4="intermittent",
    ),
    Entry(
        "can.bus", "corrupt", "sensor and actuator frames corrupted on the bus (seeded)",
        _random("TRACKING", ("auth", "stale"), _CAN_SUBJECTS,
                "a corrupted frame fails its E2E CRC (dropped, counted); a corrupted PWM "
                "frame or MAC fails authentication at the actuator node"),
        "injectors.CanBusFault",
        (_PROBABILITY, _IDS,
         _p("byte", int, 3, "payload byte flipped", minimum=0, maximum=7),
         _p("mask", int, 0x10, "bits flipped in it", minimum=1, maximum=0xFF)),
        LOCKSTEP, px4="garbage",
    ),
    Entry(
        "can.imu", "bus_off", "the IMU node goes bus-off: it neither sends nor receives",
        _detected("DEGRADED", ("stale", "heartbeat"), ("yaw", "imu")),
        "injectors.CanNodeOff", (), BOTH, px4="off",
    ),
    Entry(
        "can.babbler", "babble", "a babbling node floods the bus with top-priority frames",
        _detected("FAILSAFE", ("filter", "stale"), ("stm32", "yaw", "depth", "act")),
        "injectors.CanTraffic",
        (_p("id", int, 0, "its identifier (0 wins every arbitration)", minimum=0, maximum=0x7FF),
         _p("dlc", int, 8, "its payload length", unit="B", minimum=0, maximum=8)),
        LOCKSTEP, px4="garbage",
    ),
    Entry(
        "can.bus", "load", "benign extra load: a low-priority periodic frame",
        _random("TRACKING", ("filter",), ("stm32", *_CAN_SUBJECTS),
                "none: the bus carries it within its budget; the acceptance filters keep it "
                "out of the nodes' receive FIFOs"),
        "injectors.CanTraffic",
        (_p("id", int, 0x7F0, "its identifier (low priority)", minimum=0, maximum=0x7FF),
         _p("dlc", int, 8, "its payload length", unit="B", minimum=0, maximum=8),
         _p("period_us", int, 5000, "its period", unit="µs", minimum=50, maximum=10_000_000)),
        LOCKSTEP, px4="",
    ),
    Entry(
        "can.yaw", "spoof", "a spoofing node sends IMU_YAW frames of its own (valid E2E)",
        _compromising("TRACKING", ("counter", "rate", "innovation"), "yaw"),
        "injectors.CanSpoof",
        (_p("value", float, 1.0, "the yaw it claims", unit="rad", minimum=-3.14, maximum=3.14),),
        LOCKSTEP, px4="wrong",
    ),
    Entry(
        "can.pwm", "spoof", "a spoofing node commands the actuator node (PWM_CMD frames; "
        "TAU_ACHIEVED with ideal actuators)",
        _compromising("TRACKING", ("auth", "counter"), "act"),
        "injectors.CanSpoof",
        (_p("pulse_us", int, 1900, "the ESC pulse it commands (full chain)", unit="µs",
            minimum=1100, maximum=1900),),
        LOCKSTEP, px4="wrong",
    ),
    Entry(
        "can.bus", "replay", "frames of a recorded run (its candump .log) replayed on the bus",
        _compromising("TRACKING", ("counter", "replay"), ("yaw", "depth")),
        "injectors.CanReplay",
        (_p("file", str, None, "the run.log (candump) to replay"),
         _p("ids", tuple, SENSOR_IDS, "the identifiers replayed", minimum=0, maximum=0x7FF,
            integers=True),
         _p("offset_s", float, 0.0, "where in the recording to start", unit="s",
            minimum=0.0, maximum=36000.0)),
        LOCKSTEP, px4="",
    ),
]  # fmt: skip

# --- nodes: the Jetson and the STM32 -----------------------------------------------------------

_NODES = [
    Entry(
        "jetson", "crash", "the Jetson stops for good (no references, fixes, heartbeats)",
        _detected("FAILSAFE", "stale", ("reference", "fix", "jetson")),
        "node_injectors.JetsonCrash", (), LOCKSTEP, duration="forbidden", test_duration_s=None,
        px4="off",
    ),
    Entry(
        "jetson", "restart", "the Jetson crashes and boots again after duration_s",
        _detected("FAILSAFE", "stale", ("reference", "fix", "jetson")),
        "node_injectors.JetsonCrash", (), LOCKSTEP, px4="",
    ),
    Entry(
        "jetson", "clock_offset", "the Jetson's clock steps ahead (or behind) by offset_s",
        _detected("FAILSAFE", ("future", "stale"), ("reference", "fix")),
        "node_injectors.JetsonClock",
        (_p("offset_s", float, 0.5, "clock step", unit="s", minimum=-100.0, maximum=100.0),),
        BOTH, test_duration_s=None, px4="",
    ),
    Entry(
        "jetson", "clock_drift", "the Jetson's clock runs fast (or slow) from start_s",
        _detected("FAILSAFE", ("future", "stale"), ("reference", "fix")),
        "node_injectors.JetsonClock",
        (_p("ppm", float, 200_000.0, "rate error", unit="ppm", minimum=-500_000.0,
            maximum=500_000.0),),
        BOTH, test_duration_s=None, px4="",
    ),
    Entry(
        "stm32", "brownout", "the STM32 resets (brown-out): a fresh firmware on the same HAL",
        _detected("BOOT", "reset", "stm32"),
        "node_injectors.Stm32Reset", (), LOCKSTEP, duration="forbidden", test_duration_s=None,
        px4="",
    ),
    Entry(
        "stm32", "overrun", "the STM32's ticks take longer than their budget (a late tick)",
        _detected("TRACKING", "overrun", "stm32"),
        "node_injectors.Stm32Overrun",
        (_p("overrun_us", int, 15_000, "how long each tick takes (beyond the watchdog's "
            "timeout: it resets the STM32)", unit="µs", minimum=1, maximum=10_000_000),),
        LOCKSTEP, test_duration_s=0.2, px4="slow",
    ),
    Entry(
        "stm32", "hang", "a tick never ends: the independent watchdog resets the STM32",
        _detected("BOOT", "reset", "stm32"),
        "node_injectors.Stm32Overrun", (), LOCKSTEP, duration="forbidden", test_duration_s=None,
        px4="",
    ),
]  # fmt: skip

# --- the environment and the plant -------------------------------------------------------------

_ENVIRONMENT = [
    Entry(
        "env.disturbance", "impulse", "a short disturbance impulse (added to Eq. 48's Ω)",
        _undetected("a transient the LESO estimates and rejects"),
        "injectors.EnvironmentFault",
        (_p("omega", tuple, (1.0, 0.1, 1.0), "Ω added [Ωu, Ωr, Ωw]", unit="m/s², rad/s², m/s²",
            minimum=-100.0, maximum=100.0, length=3),),
        BOTH, test_duration_s=0.2, px4="",
    ),
    Entry(
        "env.current", "step", "a water current sets in at start_s",
        _undetected("a new constant disturbance the LESO estimates and rejects"),
        "injectors.EnvironmentFault",
        (_p("velocity", tuple, (0.1, 0.0, 0.0), "current [vx, vy, vz]", unit="m/s",
            minimum=-5.0, maximum=5.0, length=3),),
        BOTH, test_duration_s=None, px4="",
    ),
    Entry(
        "plant.gain", "drop", "the input gains drop (a lost jet's thrust: three of four)",
        _undetected("less authority: the LESO lumps the gain error into its disturbance"),
        "injectors.PlantChange",
        (_p("factor", float, 0.75, "a3, b3, c3 = nominal × factor", minimum=0.1, maximum=10.0),),
        BOTH, test_duration_s=None, px4="",
    ),
    Entry(
        "plant.drag", "add", "added drag (fouling, a caught line): damping × factor",
        _undetected("more damping: the LESO lumps it into its disturbance"),
        "injectors.PlantChange",
        (_p("factor", float, 2.0, "a1, a2, b1, b2, c1, c2 = nominal × factor",
            minimum=0.0, maximum=10.0),),
        BOTH, test_duration_s=None, px4="",
    ),
]  # fmt: skip

# --- the emulator itself -----------------------------------------------------------------------

_EMULATOR = [
    Entry(
        "sim.run", "abort", "the run stops at start_s (crash rehearsal: the recording stays "
        "readable; exit 2)",
        _undetected("the run ends: nothing for the firmware to detect", state="TRACKING"),
        "node_injectors.RunAbort", (), LOCKSTEP, duration="forbidden", test_duration_s=None, px4="",
    ),
]  # fmt: skip

CATALOGUE: tuple[Entry, ...] = tuple(
    [
        *_sensor_entries(_FIX),
        *_sensor_entries(_YAW),
        *_sensor_entries(_DEPTH),
        *_sensor_entries(_DVL),
        *_ACTUATORS,
        *_LINKS,
        *_NODES,
        *_ENVIRONMENT,
        *_EMULATOR,
    ]
)
BY_NAME: dict[str, Entry] = {e.name: e for e in CATALOGUE}
TARGETS: tuple[str, ...] = tuple(dict.fromkeys(e.target for e in CATALOGUE))

# The scenario keys of the first fault options, and the catalogue entries they stand for.
ALIASES: dict[str, str] = {
    "faults.can_drop_probability": "can.bus:drop",
    "faults.can_corrupt_probability": "can.bus:corrupt",
    "faults.uart_outage": "uart.jetson:off",
    "faults.stop_after_s": "sim.run:abort",
}


def kinds_of(target: str) -> tuple[str, ...]:
    """The kinds the catalogue has for ``target``."""
    return tuple(e.kind for e in CATALOGUE if e.target == target)


def by_mavlink(unit: int, failure_type: int) -> Entry | None:
    """The entry MAV_CMD_INJECT_FAILURE (unit, type) names, or None when there is none."""
    for e in CATALOGUE:
        if e.mavlink == (unit, failure_type):
            return e
    return None


def units(entries: Iterable[Entry] = CATALOGUE) -> dict[int, list[str]]:
    """FAILURE_UNIT → the targets it covers."""
    out: dict[int, list[str]] = {}
    for e in entries:
        if e.mavlink is not None and e.target not in out.setdefault(e.mavlink[0], []):
            out[e.mavlink[0]].append(e.target)
    return out


__all__ = ["ALIASES", "BY_NAME", "CATALOGUE", "TARGETS", "by_mavlink", "kinds_of", "units"]
