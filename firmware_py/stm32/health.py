"""Health checks of the STM32 firmware: pure integer step functions on explicit state.

Every input is judged before the control law sees it, as C firmware does it: a sample that
is not a number, outside its sensor's range, faster than the robot can move, or too far
from the observer's prediction is refused and counted (the law gets the prediction
instead); a run of refusals, a value that stays frozen while the plan says it must move,
two sources that disagree, a node that falls silent or a late tick is a fault. Each check
is one function ``state', verdict = step(params, state, sample)`` on integers in the
sensors' raw units — the DBC's LSBs (yaw 1e-4 rad, depth 0.1 mm, DVL velocity 0.1 mm/s)
and positions in mm — so it compiles to C as written. The app
(:mod:`firmware_py.stm32.app`) converts at its edge, records one :class:`Detection` per
onset and applies the reaction (docs/firmware_app.md, "Faults: detection and reaction").

Every threshold is a named constant of :class:`HealthParams` with its unit and the reason
for its value. The noise allowances and gates are sized for the sensors the firmware is
specified for (fix σ ≤ 25 mm, IMU yaw σ ≤ 0.01 rad, depth σ ≤ 10 mm, DVL σ ≤ 5 mm/s): a
noisier sensor is refused, which is the point.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

INT32_MAX = 0x7FFF_FFFF


class State(enum.IntEnum):
    """Firmware states (STM32_HB.State and HEARTBEAT.custom_mode carry them)."""

    BOOT = 0  # disarmed: outputs neutral, inputs checked, waiting for a signed arm
    ARMED = 1  # armed, waiting for the reference stream
    TRACKING = 2  # following the reference with the control law
    FAILSAFE = 3  # outputs neutral, latched until a signed disarm
    DEGRADED = 4  # a sensor input is lost: hold depth and heading on the inputs still healthy


# The checks a Detection names (docs/firmware_app.md gives the check behind each).
CHECKS: tuple[str, ...] = (
    "nan",  # the value is not a number (a sensor's invalid marker, NaN/Inf on the UART)
    "range",  # outside the sensor's range (a node saturates at the field's limit)
    "rate",  # changed faster than the robot can move
    "innovation",  # too far from the observer's prediction
    "stuck",  # frozen while the reference asks for motion
    "future",  # timestamped ahead of the tick beyond the clocks' tolerance
    "cross_check",  # depth and the fix's z disagree
    "stale",  # older than its stale limit
    "heartbeat",  # a node silent past its timeout, or reporting a fault
    "overrun",  # a tick over its budget, or a tick missed
    "watchdog",  # the independent watchdog was not kicked in time: reset
    "reset",  # the firmware booted after a reset (its first tick is late in the run)
    "lost",  # an input declared failed: a run of refusals, or past its lost limit
    "cleared",  # a lost input or a silent node healthy again
    "auth",  # a frame failed its authentication (link security)
    "replay",  # a frame replayed (link security)
    "counter",  # an E2E counter out of sequence (link security)
    "filter",  # a frame the acceptance rules refuse (link security)
)
# What a Detection is about: an input of the firmware or a node.
SUBJECTS: tuple[str, ...] = (
    "fix",
    "yaw",
    "depth",
    "reference",
    "act",
    "imu",
    "depth_node",
    "jetson",
    "stm32",
    "velocity",  # the DVL's surge and heave velocity
    "dvl_node",
)
SENSOR_INPUTS: tuple[str, ...] = ("fix", "yaw", "depth")  # what the LESO laws need
VELOCITY = "velocity"  # the DVL input: the BSC baseline's velocity feedback only


@dataclass(frozen=True, slots=True)
class Detection:
    """One fault onset the firmware saw, and the state its reaction left it in."""

    t_us: int  # [µs] the tick at which the check fired
    check: str  # one of CHECKS
    subject: str  # one of SUBJECTS
    state: State  # the firmware state after the reaction


# --- one input's samples: not a number, range, rate, innovation, future --------------------


@dataclass(frozen=True, slots=True)
class SampleLimits:
    """Plausibility and innovation gate of one input, in its raw unit.

    A sample has one or two components (the fix: x, y); distances are Euclidean, compared
    squared (int64 in C).
    """

    raw_min: int  # [raw] lowest value the sensor reports (a saturated value is below it)
    raw_max: int  # [raw] highest value the sensor reports
    rate_per_s: int  # [raw/s] fastest change of the true value
    noise: int  # [raw] allowance for the noise of two samples in the rate check
    gate: int  # [raw] largest |sample − observer prediction| accepted
    future_us: int = 0  # [µs] how far a sample's timestamp may lie ahead of the tick
    modulus: int = 0  # [raw] the value wraps with this period (yaw: 2π), 0 = it does not


@dataclass(frozen=True, slots=True)
class SampleState:
    """What one input's checks remember between samples."""

    last: tuple[int, ...] | None = None  # [raw] the last accepted sample
    last_us: int = 0  # [µs] its timestamp
    refused_run: int = 0  # consecutive refused samples
    accepted_run: int = 0  # consecutive accepted samples
    refused: int = 0  # refused samples since boot


def wrap_raw(d: int, modulus: int) -> int:
    """``d`` wrapped to [−modulus/2, modulus/2) (unchanged when modulus = 0)."""
    if modulus == 0:
        return d
    half = modulus >> 1
    return (d + half) % modulus - half


def _dist2(a: tuple[int, ...], b: tuple[int, ...], modulus: int) -> int:
    total = 0
    if modulus == 0:  # no wrap: the plain squared distance
        for ai, bi in zip(a, b, strict=True):
            d = ai - bi
            total += d * d
        return total
    for ai, bi in zip(a, b, strict=True):
        d = wrap_raw(ai - bi, modulus)
        total += d * d
    return total


def judge_sample(
    p: SampleLimits,
    s: SampleState,
    value: tuple[int, ...] | None,
    *,
    t_us: int,
    now_us: int,
    predicted: tuple[int, ...] | None,
) -> str | None:
    """The check that refuses ``value`` (taken at ``t_us``), or None when it is accepted.

    In order: "nan" (``value`` None: the sensor's invalid marker), "future" (timestamp
    beyond ``now_us + future_us``), "range", "rate" (against the last accepted sample,
    rate_per_s · Δt + noise), "innovation" (against ``predicted``, the observer's
    prediction, when there is one).
    """
    if value is None:
        return "nan"
    if t_us > now_us + p.future_us:
        return "future"
    for v in value:
        if v < p.raw_min or v > p.raw_max:
            return "range"
    if s.last is not None:
        dt_us = t_us - s.last_us if t_us > s.last_us else 0
        limit = p.rate_per_s * dt_us // 1_000_000 + p.noise
        if _dist2(value, s.last, p.modulus) > limit * limit:
            return "rate"
    if predicted is not None and _dist2(value, predicted, p.modulus) > p.gate * p.gate:
        return "innovation"
    return None


def sample_step(
    p: SampleLimits,
    s: SampleState,
    value: tuple[int, ...] | None,
    *,
    t_us: int,
    now_us: int,
    predicted: tuple[int, ...] | None,
) -> tuple[SampleState, str | None]:
    """Judge one new sample (:func:`judge_sample`) and count it: the new state and the
    check that refused it (None: accepted, it becomes the last accepted sample)."""
    verdict = judge_sample(p, s, value, t_us=t_us, now_us=now_us, predicted=predicted)
    if verdict is None:
        assert value is not None
        return SampleState(value, t_us, 0, s.accepted_run + 1, s.refused), None
    return SampleState(s.last, s.last_us, s.refused_run + 1, 0, s.refused + 1), verdict


def refused_step(s: SampleState) -> SampleState:
    """A sample its decoder refused (a sensor's invalid marker, a value outside its wire
    field): counted as refused without being judged."""
    return SampleState(s.last, s.last_us, s.refused_run + 1, 0, s.refused + 1)


def missed_step(s: SampleState) -> SampleState:
    """No new sample this tick: an accepted run is broken, a refused run is not extended
    (the input's age says how long it has been missing)."""
    return SampleState(s.last, s.last_us, s.refused_run, 0, s.refused)


# --- frozen values ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class StuckLimits:
    """When a value that does not change is a stuck sensor."""

    repeats: int  # consecutive samples equal to the one before
    expected: int  # [raw] change the reference asked for over those samples


@dataclass(frozen=True, slots=True)
class StuckState:
    """The run of identical samples."""

    previous: tuple[int, ...] | None = None  # [raw] the previous sample
    repeats: int = 0  # samples equal to the one before, in a row
    expected: int = 0  # [raw] change the reference asked for during the run


def stuck_step(
    p: StuckLimits, s: StuckState, value: tuple[int, ...], expected: int
) -> tuple[StuckState, bool]:
    """One new sample ``value``; ``expected`` [raw] is how much the reference moved the
    measured quantity since the previous sample (|r_ref|·T, |w_ref|·T, |u_ref|·T). Stuck: the
    value repeated ``p.repeats`` times while the reference moved it by ``p.expected`` or
    more."""
    if s.previous is not None and value == s.previous:
        moved = s.expected + (expected if expected >= 0 else -expected)
        n = StuckState(value, s.repeats + 1, moved if moved < INT32_MAX else INT32_MAX)
    else:
        n = StuckState(value, 0, 0)
    return n, n.repeats >= p.repeats and n.expected >= p.expected


# --- two sources of one quantity --------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AgreeLimits:
    """When two measurements of one quantity disagree."""

    tolerance: int  # [raw] largest |a − b| of healthy sources
    samples: int  # consecutive disagreeing samples that make a fault


@dataclass(frozen=True, slots=True)
class AgreeState:
    """The run of disagreeing samples."""

    run: int = 0


def agree_step(p: AgreeLimits, s: AgreeState, a: int, b: int) -> tuple[AgreeState, bool]:
    """One pair of samples: the new run, and whether the sources disagree for good."""
    d = a - b
    if -p.tolerance <= d <= p.tolerance:
        return AgreeState(0), False
    n = AgreeState(s.run + 1)
    return n, n.run >= p.samples


# --- node heartbeats ------------------------------------------------------------------------

NODE_OPERATIONAL = 1  # STM32_HB/ACT_HB/IMU_HB/DEPTH_HB.State: 1 operational
NODE_SAFE = 2  # 2 safe: outputs neutral
NODE_FAULT = 3  # 3 fault
FAULT_FLAG_SENSOR = 0x08  # FaultFlags bit 3: sensor/actuator fault


@dataclass(frozen=True, slots=True)
class HeartbeatState:
    """The newest heartbeat of one node."""

    last_us: int | None = None  # [µs] when it arrived (None: not yet)
    node_state: int = NODE_OPERATIONAL  # its State signal
    fault_flags: int = 0  # its FaultFlags signal
    safe_run: int = 0  # heartbeats in a row with State 2 (outputs neutral)


def heartbeat_received(s: HeartbeatState, t_us: int, node_state: int, flags: int) -> HeartbeatState:
    """A new heartbeat of the node arrived at ``t_us``."""
    run = s.safe_run + 1 if node_state == NODE_SAFE else 0
    return HeartbeatState(t_us, node_state, flags, run)


def heartbeat_silent(s: HeartbeatState, now_us: int, timeout_us: int, since_us: int) -> bool:
    """No heartbeat for longer than ``timeout_us`` (counted from ``since_us``, the boot,
    when none came yet)."""
    last = s.last_us if s.last_us is not None else since_us
    return now_us - last > timeout_us


def heartbeat_faulty(s: HeartbeatState, safe_heartbeats: int = 0) -> bool:
    """The node reports a fault (State 3 or FaultFlags bit 3); with ``safe_heartbeats`` > 0
    (the actuator node) also State 2 in that many heartbeats in a row: its outputs have
    been neutral that long, it does not get our commands."""
    if s.last_us is None:
        return False
    if s.node_state == NODE_FAULT or s.fault_flags & FAULT_FLAG_SENSOR:
        return True
    return 0 < safe_heartbeats <= s.safe_run


# --- the tick itself ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TimingLimits:
    """Tick budget and the independent watchdog (IWDG)."""

    budget_us: int  # [µs] longest tick, start to end
    gap_us: int  # [µs] longest interval between two tick starts
    watchdog_us: int  # [µs] IWDG timeout: longest interval between two kicks


@dataclass(frozen=True, slots=True)
class TimingState:
    """When the last tick started and when the watchdog was last kicked."""

    last_start_us: int | None = None
    last_kick_us: int | None = None


def tick_start_step(p: TimingLimits, s: TimingState, now_us: int) -> tuple[TimingState, bool, bool]:
    """A tick starts at ``now_us``: (state, a tick was missed, the watchdog expired)."""
    missed = s.last_start_us is not None and now_us - s.last_start_us > p.gap_us
    expired = s.last_kick_us is not None and now_us - s.last_kick_us > p.watchdog_us
    return TimingState(now_us, s.last_kick_us), missed, expired


def tick_end_step(
    p: TimingLimits, s: TimingState, start_us: int, end_us: int
) -> tuple[TimingState, bool]:
    """The tick that started at ``start_us`` ends at ``end_us`` and kicks the watchdog:
    (state, it overran its budget)."""
    return TimingState(s.last_start_us, end_us), end_us - start_us > p.budget_us


# --- the thresholds -----------------------------------------------------------------------


# [µs] a CAN sample is stamped on arrival: a frame drained during the tick may arrive after
# the tick's (latched) start, never a period later
CAN_STAMP_AHEAD_US = 20_000


def _fix_limits() -> SampleLimits:
    return SampleLimits(
        raw_min=-1_000_000,  # [mm] the receiver's position limit (FieldLimits.position_m)
        raw_max=1_000_000,
        rate_per_s=2_000,  # [mm/s] top surge speed 1.0 m/s (τu = 4 N, a1, a2), ×2 for currents
        noise=285,  # [mm] 8·√2·σ for the locating system's σ = 25 mm
        gate=400,  # [mm] 8 × the surge observer's innovation, 2σ per axis at σ = 25 mm
        future_us=5_000,  # [µs] time-sync error between the Jetson's clock and the STM32's
    )


def _yaw_limits() -> SampleLimits:
    return SampleLimits(
        raw_min=-31_416,  # [1e-4 rad] IMU_YAW.Yaw is wrapped to (−π, π]
        raw_max=31_416,
        rate_per_s=60_000,  # [1e-4 rad/s] top yaw rate 4.4 rad/s (τr = 0.5 N·m, b1..b3), margin
        noise=1_131,  # [1e-4 rad] 8·√2·σ for the IMU's σ = 0.01 rad
        gate=1_500,  # [1e-4 rad] 8 × the yaw observer's innovation, 1.8σ at σ = 0.01 rad
        future_us=CAN_STAMP_AHEAD_US,
        modulus=62_832,  # [1e-4 rad] 2π
    )


def _depth_limits() -> SampleLimits:
    return SampleLimits(
        raw_min=-99_999,  # [0.1 mm] DEPTH.Depth range [−10, 300] m: the node saturates at its
        raw_max=2_999_999,  # ends, so a value at an end is out of range
        rate_per_s=20_000,  # [0.1 mm/s] top heave speed 1.0 m/s (τw = 4 N, c1, c2), ×2 margin
        noise=1_140,  # [0.1 mm] 8·√2·σ for the pressure sensor's σ = 10 mm
        gate=1_800,  # [0.1 mm] 8 × the heave observer's innovation, 2.2σ at σ = 10 mm
        future_us=CAN_STAMP_AHEAD_US,
    )


def _velocity_limits() -> SampleLimits:
    return SampleLimits(
        raw_min=-32_765,  # [0.1 mm/s] DVL_VEL.Surge, Heave ±3.2766 m/s: the node saturates at
        raw_max=32_765,  # ±32766, so a value at an end is out of range
        # [0.1 mm/s per s] top acceleration (u, w): a3·4 N = 9.6 m/s², c3·4 N = 11.2 m/s²,
        # 14.8 m/s² together, ×2 for the disturbance and the currents
        rate_per_s=300_000,
        noise=566,  # [0.1 mm/s] 8·√2·σ for the DVL's σ = 5 mm/s
        gate=0,  # no observer predicts it (the BSC baseline has none; the LESO laws ignore it)
        future_us=CAN_STAMP_AHEAD_US,
    )


def _reference_limits() -> SampleLimits:
    return SampleLimits(
        raw_min=-1_000_000,  # [mm] the receiver's position limit
        raw_max=1_000_000,
        rate_per_s=10_000,  # [mm/s] the receiver's velocity limit (FieldLimits.velocity_m_s)
        noise=50,  # [mm] float32 rounding of positions up to 1000 m, with margin
        gate=0,  # no observer predicts the reference: no gate
        future_us=45_000,  # [µs] the Jetson sends one tick ahead: two ticks + 5 ms sync
    )


@dataclass(frozen=True, slots=True)
class HealthParams:
    """Every threshold of the health checks (``static const`` in the C firmware)."""

    fix: SampleLimits = field(default_factory=_fix_limits)
    yaw: SampleLimits = field(default_factory=_yaw_limits)
    depth: SampleLimits = field(default_factory=_depth_limits)
    velocity: SampleLimits = field(default_factory=_velocity_limits)
    reference: SampleLimits = field(default_factory=_reference_limits)
    # stuck: 10 repeats (0.2 s) while the reference turned 0.01 rad / moved 20 mm — 100
    # and 200 LSB, so a healthy sensor at rest between two LSB steps is not taken for stuck
    # (no stuck check on the DVL: a constant velocity is what cruising reads)
    yaw_stuck: StuckLimits = field(default_factory=lambda: StuckLimits(10, 100))
    depth_stuck: StuckLimits = field(default_factory=lambda: StuckLimits(10, 200))  # [0.1 mm]
    fix_stuck: StuckLimits = field(default_factory=lambda: StuckLimits(10, 20))  # [mm] |u_ref|·T
    # depth against the fix's z [0.1 mm]: the fix is one tick older (≤ 20 mm at 1 m/s), the
    # sensors' noise (8·√2·10 mm) and the locating system's z error (≤ 150 mm): 300 mm,
    # for 5 samples in a row (one tick of disagreement is a glitch the gates handle)
    depth_fix: AgreeLimits = field(default_factory=lambda: AgreeLimits(3_000, 5))
    refused_run_lost: int = 5  # refused samples in a row that make an input lost (0.1 s)
    accepted_run_cleared: int = 10  # accepted samples in a row that clear it in BOOT (0.2 s)
    node_heartbeat_timeout_us: int = 300_000  # [µs] 3 periods of 100 ms: two lost tolerated
    # the actuator node neutral (State 2) in 3 heartbeats in a row, 0.2-0.3 s: longer than
    # a few lost command sets, for which it goes neutral for a tick and comes back
    act_safe_heartbeats: int = 3
    jetson_heartbeat_timeout_us: int = 3_500_000  # [µs] 3.5 periods of the Jetson's 1 Hz
    # budget: half the 20 ms period (the rest is the UART/CAN ISRs and the PWM frames'
    # transit before the next sensor instant); gap: a tick starting two periods after the
    # previous one means one was missed; IWDG 100 ms = 5 ticks
    timing: TimingLimits = field(default_factory=lambda: TimingLimits(10_000, 40_000, 100_000))
    reset_after_us: int = 500_000  # [µs] a first tick later than this follows a reset


__all__ = [
    "CHECKS",
    "FAULT_FLAG_SENSOR",
    "NODE_FAULT",
    "NODE_OPERATIONAL",
    "NODE_SAFE",
    "SENSOR_INPUTS",
    "SUBJECTS",
    "VELOCITY",
    "AgreeLimits",
    "AgreeState",
    "Detection",
    "HealthParams",
    "HeartbeatState",
    "SampleLimits",
    "SampleState",
    "State",
    "StuckLimits",
    "StuckState",
    "TimingLimits",
    "TimingState",
    "agree_step",
    "heartbeat_faulty",
    "heartbeat_received",
    "heartbeat_silent",
    "judge_sample",
    "missed_step",
    "refused_step",
    "sample_step",
    "stuck_step",
    "tick_end_step",
    "tick_start_step",
    "wrap_raw",
]
