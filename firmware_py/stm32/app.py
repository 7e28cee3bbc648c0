"""The STM32 firmware application: one 20 ms tick, talking to the world only through the HAL.

Per tick (called every 20,000 µs by the timer interrupt, here by the scheduler):

1. the tick's timing: a tick missed since the last one, the independent watchdog;
2. drain the UART (MAVLink 2 from the Jetson: reference stream, position fix, heartbeat,
   COMMAND_LONG) and the CAN receive FIFO (IMU yaw and yaw rate, depth, DVL velocities,
   node heartbeats); every bad frame is dropped and counted by the codecs' receivers;
3. judge every new sample (:mod:`firmware_py.stm32.health`): not a number, range, rate,
   innovation against the observer's prediction, stuck, depth against the fix's z; a
   refused sample is counted and replaced by the prediction, a run of refusals loses the
   input;
4. commands (arm, disarm, mode), freshness of the inputs (stale, lost), the nodes'
   heartbeats, and the state machine (below);
5. in TRACKING the control law on the reference; in DEGRADED the law holding depth and
   heading on the inputs still healthy; otherwise the failsafe outputs (ESCs neutral,
   servos holding the "H" pose);
6. outputs: the 18 PWM channels to the timers (``PwmOutput``) and mirrored on CAN to the
   actuator node, the achieved τ frame (ideal-actuator rehearsal), the STM32 heartbeat,
   MAVLink telemetry at the rates of the telemetry profile; then the watchdog is kicked.

State machine (docs/firmware_app.md has every transition)::

    BOOT ──arm (inputs healthy)──▶ ARMED ──reference fresh──▶ TRACKING
      ▲                              │                          │ a sensor input lost
      │                              │                          ▼
      │                              │                       DEGRADED
      │                              ▼                          │
      └───────── disarm ──────── FAILSAFE ◀── reference lost, actuator node lost,
                                              no depth source, BSC without its
                                              velocities ──┘ (from any armed state)

FAILSAFE and DEGRADED are latched until a signed disarm; the watchdog resets to BOOT.
Each detection is recorded once per onset (:attr:`FirmwareApp.detections`); other code
reports its own through :meth:`FirmwareApp.detect`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.errors import ParameterError
from firmware_py.signals import CONTROL_PERIOD_US, Measurement, Reference
from firmware_py.stm32.hal import Hal
from firmware_py.stm32.health import (
    CHECKS,
    SENSOR_INPUTS,
    SUBJECTS,
    VELOCITY,
    AgreeState,
    Detection,
    HealthParams,
    HeartbeatState,
    SampleState,
    State,
    StuckState,
    TimingState,
    agree_step,
    heartbeat_faulty,
    heartbeat_received,
    heartbeat_silent,
    missed_step,
    refused_step,
    sample_step,
    stuck_step,
    tick_end_step,
    tick_start_step,
)
from firmware_py.stm32.prediction import Prediction, predict, rest_channels
from firmware_py.stm32.pwm import PwmParams, failsafe_frame
from firmware_py.tick import TickFirmware, TickResult
from protocols import budget
from protocols.can_codec import CanReceiver, CanTransmitter, acceptance_filters, load_database
from protocols.frames import CanFrame
from protocols.mavlink_codec import (
    DEFAULT_INITIAL_TIMESTAMP,
    JETSON_COMPONENT_ID,
    MavlinkEncoder,
    MavlinkReceiver,
    SigningConfig,
    stm32_encoder,
    stm32_receiver,
)
from protocols.mavlink_messages import (
    CommandAck,
    CommandLong,
    Heartbeat,
    PositionTargetLocalNed,
    VisionPositionEstimate,
)
from protocols.mavlink_world import (
    HealthReport,
    LesoDisturbance,
    StateEstimate,
    YawEstimate,
    attitude_from_yaw,
    debug_vect_from_disturbance,
    fix_from_vision_position,
    local_position_from_estimate,
    reference_from_position_target,
    servo_outputs_from_pulses,
    sys_status_from_health,
)
from protocols.secoc import DEFAULT_PWM_KEY, PwmAuthenticator
from protocols.signing_time import STORAGE_KEY, SigningClock, decode_stored, encode_stored

PWM_CHANNELS = 18
_DB = load_database()  # the raw units below are the DBC's scales (cantools' C header in C)
YAW_LSB_RAD: float = _DB.message("IMU_YAW").signal("Yaw").scale  # [rad] 1e-4
YAW_RATE_LSB_RAD_S: float = _DB.message("IMU_YAW").signal("YawRate").scale  # [rad/s] 1e-4
DEPTH_LSB_M: float = _DB.message("DEPTH").signal("Depth").scale  # [m] 1e-4 (0.1 mm)
VELOCITY_LSB_M_S: float = _DB.message("DVL_VEL").signal("Surge").scale  # [m/s] 1e-4, Heave too
MM_PER_M = 1000  # [mm/m] positions are judged in mm
TAU_FORCE_LSB_N = 2.0**-12  # [N] TAU_ACHIEVED.TauU raw unit (DBC)
TAU_HEAVE_LSB_N = 2.0**-16  # [N] TAU_ACHIEVED.TauW raw unit (DBC)
TAU_MOMENT_LSB_NM = 2.0**-15  # [N·m] TAU_ACHIEVED.TauR raw unit (DBC)
HEARTBEAT_PERIOD_TICKS = 5  # 100 ms STM32 CAN heartbeat
MODE_TRACKING = 1  # custom_mode: follow the reference stream (the only flight mode)
FAULT_FLAG_STALE = 0x01  # STM32_HB.FaultFlags bit 0: an input stale
FAULT_FLAG_SATURATED = 0x04  # bit 2: output saturated
FAULT_FLAG_FAULT = 0x08  # bit 3: a sensor or actuator fault (an input or node lost)

INPUTS = ("reference", "fix", "yaw", "depth")  # the ages a TickReport carries, in order
# every input with an age: the DVL's velocity too (only the BSC baseline needs it)
AGED_INPUTS = (*INPUTS, VELOCITY)
# STM32_HB.State of the DBC: 0 boot, 1 operational, 2 safe (outputs neutral), 3 fault
NODE_STATE = {
    State.BOOT: 0,
    State.ARMED: 1,
    State.TRACKING: 1,
    State.FAILSAFE: 2,
    State.DEGRADED: 3,  # operating on the inputs still healthy
}
ARMED_STATES = (State.ARMED, State.TRACKING, State.DEGRADED)
CONTROL_STATES = (State.TRACKING, State.DEGRADED)
# heartbeat messages of the CAN nodes → the node; the input a sensor node measures
NODE_HEARTBEATS = {
    "ACT_HB": "act",
    "IMU_HB": "imu",
    "DEPTH_HB": "depth_node",
    "DVL_HB": "dvl_node",
}
NODE_INPUT = {"imu": "yaw", "depth_node": "depth", "dvl_node": VELOCITY}
# the sensor frames, their input and value signals: a dropped frame is looked at for a marker
SENSOR_FRAMES = {
    "IMU_YAW": ("yaw", ("Yaw", "YawRate")),
    "DEPTH": ("depth", ("Depth",)),
    "DVL_VEL": (VELOCITY, ("Surge", "Heave")),
}
# MAVLink messages of the inputs (a drop for a bad value is a refused sample)
UART_INPUTS = {"VISION_POSITION_ESTIMATE": "fix", "SET_POSITION_TARGET_LOCAL_NED": "reference"}
UART_DROP_CHECK = {"non_finite": "nan", "out_of_range": "range"}
# frames the signing rules refuse: the check that reports them (docs/icd.md, Signing)
UART_LINK_CHECK = {
    "bad_signature": "auth",
    "unsigned": "auth",
    "overlap": "auth",
    "replayed": "replay",
    "future": "future",
}
# CAN frames the receive rules refuse as not new, or that the acceptance filter should have
# kept out: the check, and the subject of each message
CAN_LINK_CHECK = {
    "counter_conflict": "counter",
    "replayed": "counter",
    "filtered": "filter",
    "unknown_id": "filter",
}
CAN_SUBJECT = {
    "IMU_YAW": "yaw",
    "DEPTH": "depth",
    "DVL_VEL": VELOCITY,
    "ACT_HB": "act",
    "IMU_HB": "imu",
    "DEPTH_HB": "depth_node",
    "DVL_HB": "dvl_node",
}
CAN_RX_MESSAGES = tuple(CAN_SUBJECT)  # the filter's ids
NV_WRITE_PERIOD_US = 10_000_000  # [µs] the signing time is stored this often (≤ 1 min)
ACT_FLAG_AUTH_FAILED = 0x10  # ACT_HB FaultFlags bit 4: it refused unauthenticated commands
# what each check does beyond recording it (docs/firmware_app.md, "Faults")
REACTIONS: dict[str, str] = {
    "nan": "refuse",
    "range": "refuse",
    "rate": "refuse",
    "innovation": "refuse",
    "future": "refuse",
    "stuck": "lose",
    "cross_check": "lose",
    "lost": "lose",
    "stale": "record",
    "heartbeat": "node",
    "overrun": "record",
    "watchdog": "reset",
    "reset": "record",
    "cleared": "record",
    "auth": "record",
    "replay": "record",
    "counter": "record",
    "filter": "record",
}
assert set(REACTIONS) == set(CHECKS)


@dataclass(frozen=True, slots=True)
class AppConfig:
    """Firmware configuration (flash constants in the C firmware)."""

    # [µs] an input older than this is counted stale
    stale_us: tuple[int, int, int, int] = (40_000, 60_000, 40_000, 40_000)
    # [µs] an input older than this is lost: the reference sends the firmware to FAILSAFE,
    # a sensor input to DEGRADED
    failsafe_us: tuple[int, int, int, int] = (200_000, 500_000, 200_000, 200_000)
    # [µs] the DVL's stale and lost limits, as the other CAN inputs' (a lost DVL sends the
    # BSC baseline to FAILSAFE; the LESO laws count and flag it only)
    velocity_stale_us: int = 40_000
    velocity_failsafe_us: int = 200_000
    # the law has no observer and runs on the measured velocities (the BSC baseline): the
    # DVL and the IMU are needed to arm and to stay armed
    velocity_required: bool = False
    boot_grace_us: int = 500_000  # [µs] inputs missing at boot are not counted stale before
    telemetry_profile: str = budget.DEFAULT_PROFILE
    signing: SigningConfig | None = field(default_factory=SigningConfig)
    send_tau_frame: bool = False  # ideal-actuator rehearsal: the plant applies τ directly
    health: HealthParams = field(default_factory=HealthParams)
    # [10 µs since 2015-01-01] the RTC at t = 0: the session's start (signing time)
    session_start: int = DEFAULT_INITIAL_TIMESTAMP
    pwm_key: bytes = DEFAULT_PWM_KEY  # the PWM frames' MAC key (SecOC key id 1)


@dataclass
class AppCounters:
    """Sticky counters reported in SYS_STATUS and recorded."""

    ticks: int = 0
    stale: dict[str, int] = field(default_factory=lambda: dict.fromkeys(AGED_INPUTS, 0))
    failsafe_entries: int = 0
    degraded_entries: int = 0
    arm_refused: int = 0
    commands: int = 0
    saturated_ticks: int = 0
    uart_tx_dropped: int = 0
    can_tx_dropped: int = 0
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(AGED_INPUTS, 0))
    overruns: int = 0
    watchdog_resets: int = 0
    detections: int = 0
    # telemetry fields saturated at their wire limits, per MAVLink message (the encoder's)
    telemetry_saturated: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class TickReport:
    """What one tick saw and did (recorded by the bridge; not used by the firmware)."""

    t_us: int
    state: State
    ages_us: tuple[int | None, int | None, int | None, int | None]  # per INPUTS
    measurement: Measurement | None
    reference: Reference | None
    result: TickResult | None
    pulses_us: tuple[int, ...]
    uart_rx_bytes: int
    can_rx_frames: int
    detections: tuple[Detection, ...] = ()  # recorded during this tick


# The failsafe frame of the default PWM map: a const table in flash (an immutable tuple).
FAILSAFE_PULSES: tuple[int, ...] = failsafe_frame(PwmParams())


def failsafe_pulses() -> tuple[int, ...]:
    """ESCs neutral (zero thrust), ankles at 0 rad, hips, knees and shells in their pose."""
    return FAILSAFE_PULSES


def reference_from_wire(msg: PositionTargetLocalNed) -> Reference:
    """The firmware's Reference from a SET_POSITION_TARGET_LOCAL_NED (SPEC §2).

    u_ref = sqrt(ẋ² + ẏ²), u̇_ref = (ẋẍ + ẏÿ)/u_ref, w_ref = ż, ẇ_ref = z̈, r_ref = yaw_rate;
    ṙ_ref is not on the wire (no jerk field) and is taken as 0, exact for the paper's spiral
    and raster, whose r_ref is piecewise constant.
    """
    rs = reference_from_position_target(msg)
    u = math.hypot(rs.vx, rs.vy)
    u_dot = (rs.vx * rs.ax + rs.vy * rs.ay) / u if u > 0.0 else 0.0
    return Reference(
        rs.t_us, rs.x, rs.y, rs.z, rs.vx, rs.vy, rs.vz, rs.ax, rs.ay, rs.az,
        rs.theta, u, rs.r, rs.vz, u_dot, 0.0, rs.az,
    )  # fmt: skip


def hold_reference(t_us: int, x: float, y: float, z: float, theta: float) -> Reference:
    """The reference of DEGRADED: stay at (x, y) — the position in use, so no surge is
    asked — at depth z and heading θ, every rate and acceleration zero."""
    return Reference(
        t_us, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, theta, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    )


def _mm(value: float) -> int | None:
    """A position [m] in whole mm at the HAL edge (C: ``isfinite`` then ``lroundf``)."""
    return round(value * MM_PER_M) if math.isfinite(value) else None


def _raw(value: float, lsb: float) -> int | None:
    """A value in whole raw units of ``lsb`` at the HAL edge (C: ``isfinite``, ``lroundf``)."""
    return round(value / lsb) if math.isfinite(value) else None


def _wrap_pi(angle: float) -> float:
    w = math.remainder(angle, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


@dataclass(slots=True)
class _Pending:
    """The newest sample of an input drained this tick (None value: refused by the decoder,
    ``check`` says why)."""

    t_us: int
    value: tuple[int, ...] | None
    check: str = "nan"
    fix: tuple[float, float, float] | None = None  # the fix as it came [m]: x, y, z
    rate: int = 0  # [1e-4 rad/s] the IMU sample's yaw rate (raw)


class FirmwareApp:
    """The STM32 application (static state in the C firmware; one instance here)."""

    def __init__(
        self,
        hal: Hal,
        control_factory: Callable[[], TickFirmware],
        config: AppConfig | None = None,
    ) -> None:
        self.clock, self.uart, self.can, self.pwm = hal.clock, hal.uart, hal.can, hal.pwm
        self.control_factory = control_factory
        # one law built at power-up and dropped: its constants (flash in the C firmware,
        # the LESO's gap tables among them) are computed here, not in the tick that
        # enters TRACKING
        control_factory()
        self.config = config if config is not None else AppConfig()
        self.limits = self.config.health
        # signing time: the RTC (backup domain, it survives a reset), never behind the
        # timestamp kept in the persistent storage
        self.nv = hal.nv
        boot_us = self.clock.micros()
        stored = decode_stored(self.nv.read(STORAGE_KEY)) if self.nv is not None else None
        self.signing_clock = SigningClock(self.config.session_start, stored=stored, boot_us=boot_us)
        self._stored_us = boot_us  # [µs] when the signing time was last stored
        key = self.config.signing.key if self.config.signing is not None else None
        self.rx: MavlinkReceiver = stm32_receiver(key=key, clock=self.signing_clock)
        self.rx.add_drop_listener(self._on_uart_drop)
        self.rx.add_drop_listener(self._on_link_refusal)
        signed = None if self.config.signing is not None else ()  # signing off: sign nothing
        self.tx: MavlinkEncoder = stm32_encoder(
            signing=self.config.signing,
            signed_messages=signed,
            saturate=True,
            clock=self.signing_clock,
        )
        self.pwm_auth = PwmAuthenticator(self.signing_clock, self.config.pwm_key)
        self.can.set_filters(acceptance_filters(CAN_RX_MESSAGES))  # the hardware filter banks
        self.can_rx = CanReceiver(accept=CAN_RX_MESSAGES)
        self.can_rx.add_drop_listener(self._on_can_refusal)
        self.can_tx = CanTransmitter()
        db = load_database()
        # per sensor frame id: (message, input, per value signal: (its index, invalid markers))
        self._sensor_frames: dict[
            int, tuple[str, str, tuple[tuple[int, tuple[int, int]], ...]]
        ] = {}
        for message, (name, signals) in SENSOR_FRAMES.items():
            layout = db.message(message)
            values = []
            for signal in signals:
                top = 1 << (layout.signal(signal).length - 1)  # its raw type's extremes mark
                values.append((layout.signal_names.index(signal), (top - 1, -top)))  # no reading
            self._sensor_frames[layout.frame_id] = (message, name, tuple(values))
        self._layouts = {fid: db.message(v[0]) for fid, v in self._sensor_frames.items()}
        self._range_drops = dict.fromkeys(SENSOR_FRAMES, 0)
        # the telemetry schedule, fixed at start-up (a const table in the C firmware)
        self.schedule = tuple(
            e
            for e in budget.schedule(self.config.telemetry_profile)
            if e.direction.value == "stm32_to_jetson"
        )
        # its rows as the tick loop reads them: (key, event, period [ticks], phase [tick])
        self._telemetry_table = tuple(
            (e.key, e.event, e.period_ticks, e.phase_tick) for e in self.schedule
        )
        # the stale and lost limits per AGED_INPUTS [µs]
        cfg = self.config
        self._stale_us = (*cfg.stale_us, cfg.velocity_stale_us)
        self._lost_us = (*cfg.failsafe_us, cfg.velocity_failsafe_us)
        self.counters = AppCounters()
        self.counters.telemetry_saturated = self.tx.saturated
        self.detections: list[Detection] = []
        self._tick_detections: list[Detection] = []
        self._seen: dict[tuple[str, str], int] = {}  # (check, subject) → last tick it fired
        self.timing = TimingState()
        self._booted = False  # the first tick has run
        self._origin_us = 0  # [µs] the boot the grace periods count from (a reset moves it)
        self.tick_index = 0
        self._cold_start()

    def _cold_start(self) -> None:
        """Everything RAM holds, as after a power-up or a reset."""
        self.state = State.BOOT
        self.control: TickFirmware | None = None
        self.last_result: TickResult | None = None
        self.pulses: tuple[int, ...] = failsafe_pulses()
        self.pending_acks: list[CommandAck] = []
        self.pending_commands: list[tuple[CommandLong, int, int]] = []
        # newest accepted inputs and their times [µs] (measurement time where the wire has it)
        self.refs: list[Reference] = []  # up to two: the Jetson sends one tick ahead
        self.ref_rx_us: int | None = None
        self.fix: tuple[float, float] | None = None
        self.fix_z: float | None = None  # [m] the fix's z (z up): the depth's cross-check
        self.fix_us: int | None = None
        self.yaw: float | None = None
        self.yaw_rate = 0.0  # [rad/s] r of the last accepted IMU sample
        self.yaw_us: int | None = None
        self.z: float | None = None
        self.z_us: int | None = None
        self.vel: tuple[float, float] | None = None  # [m/s] the DVL's u, w (w up)
        self.vel_us: int | None = None
        self.jetson_hb_us: int | None = None
        # health of each input and node
        self.samples: dict[str, SampleState] = {n: SampleState() for n in AGED_INPUTS}
        self.stuck = {"fix": StuckState(), "yaw": StuckState(), "depth": StuckState()}
        self.depth_fix = AgreeState()
        self.lost: dict[str, bool] = dict.fromkeys((*SENSOR_INPUTS, VELOCITY), False)
        self.ref_lost = False
        self.heartbeats: dict[str, HeartbeatState] = {
            n: HeartbeatState() for n in (*NODE_HEARTBEATS.values(), "jetson")
        }
        self.node_bad: dict[str, bool] = dict.fromkeys(self.heartbeats, False)
        self.hold: tuple[float, float] | None = None  # DEGRADED: (z [m], θ [rad]) held
        self._pending: dict[str, _Pending | None] = dict.fromkeys(AGED_INPUTS)
        self._accepted: dict[str, bool] = dict.fromkeys(AGED_INPUTS, False)  # this tick
        # [ticks] per observer channel (surge, yaw, heave): the run of ticks whose sample was
        # the observer's prediction, handed to the law with the next measured sample
        self._missed = [0, 0, 0]
        self._meas_xy: tuple[float, float] | None = None  # the position the law used

    # --- detections ----------------------------------------------------------------------

    def detect(self, check: str, subject: str) -> Detection | None:
        """Report that ``check`` fired for ``subject`` now; apply the documented reaction.

        The Detection is recorded once per onset: a check that fires again in the next tick
        continues the same onset. Returns the Detection when one was recorded. The
        reactions (docs/firmware_app.md): "refuse" checks only record here (the sample is
        refused where it is judged), "lose" checks lose the input (DEGRADED or FAILSAFE
        while armed), "heartbeat" on the actuator node sends an armed firmware to FAILSAFE,
        "watchdog" resets to BOOT; the others record and count.
        """
        if check not in REACTIONS:
            raise ParameterError("check", check, f"one of {CHECKS}")
        if subject not in SUBJECTS:
            raise ParameterError("subject", subject, f"one of {SUBJECTS}")
        now = self.clock.micros()
        reaction = REACTIONS[check]
        if reaction == "lose":
            if subject == "reference":
                self.ref_lost = True
            elif subject in self.lost:
                self.lost[subject] = True
                # cleared only by a new run of accepted samples (in BOOT)
                self.samples[subject] = replace(self.samples[subject], accepted_run=0)
            self._update_state(now)
        elif reaction == "node" and subject == "act":
            self.node_bad["act"] = True
            self._update_state(now)
        elif reaction == "reset":
            self._reset(now)
        key = (check, subject)
        last = self._seen.get(key)
        self._seen[key] = self.tick_index
        if last is not None and last >= self.tick_index - 1:
            return None
        d = Detection(now, check, subject, self.state)
        self.detections.append(d)
        self._tick_detections.append(d)
        self.counters.detections += 1
        return d

    def _reset(self, now: int) -> None:
        """The watchdog's reset: RAM is lost, the firmware boots again (counters are kept:
        the C firmware keeps them and the reset cause in backup registers)."""
        self.counters.watchdog_resets += 1
        self._cold_start()
        self._origin_us = now

    # --- inputs --------------------------------------------------------------------------

    def _on_uart_drop(self, kind: str, name: str) -> None:
        """The receiver dropped a frame: a bad value in an input's message is its sample,
        refused."""
        check = UART_DROP_CHECK.get(kind)
        subject = UART_INPUTS.get(name)
        if check is None or subject is None:
            return
        if subject == "fix":
            self._pending["fix"] = _Pending(self.clock.micros(), None, check)
        else:
            self._refuse_now("reference", check)  # references are judged as they arrive

    def _refuse_now(self, name: str, check: str) -> None:
        """A sample refused as it arrives (not kept for the tick's judgement)."""
        self.samples[name] = refused_step(self.samples[name])
        self.counters.refused[name] += 1
        if not self.lost.get(name, False):
            self.detect(check, name)

    def _on_link_refusal(self, kind: str, name: str) -> None:
        """The signing rules refused a frame (forged, replayed, from the future)."""
        check = UART_LINK_CHECK.get(kind)
        if check is not None:
            self.detect(check, UART_INPUTS.get(name, "jetson"))

    def _on_can_refusal(self, kind: str, name: str, t_us: int) -> None:
        """The CAN receive rules refused a frame as not new (a second sender, a replay),
        or one got past the acceptance filter."""
        check = CAN_LINK_CHECK.get(kind)
        if check is not None:
            self.detect(check, CAN_SUBJECT.get(name, "stm32"))

    def store_signing_time(self) -> None:
        """Write the signing time to the persistent storage (no storage: nothing)."""
        if self.nv is not None:
            now = self.clock.micros()
            self.nv.write(STORAGE_KEY, encode_stored(self.signing_clock.stored_value(now)))
            self._stored_us = now

    def shutdown(self) -> None:
        """An orderly stop (power-down): the signing time is stored."""
        self.store_signing_time()

    def _drain_uart(self, now: int) -> int:
        data = self.uart.read()
        for rec in self.rx.feed(data, now):
            msg = rec.message
            if isinstance(msg, PositionTargetLocalNed):
                self._reference_in(now, reference_from_wire(msg))
            elif isinstance(msg, VisionPositionEstimate):
                fix = fix_from_vision_position(msg)
                if fix.t_us > now + self.limits.fix.future_us:
                    self._refuse_now("fix", "future")  # it must not hide the fixes after it
                elif self.fix_us is None or fix.t_us >= self.fix_us:
                    x, y = _mm(fix.x), _mm(fix.y)
                    value = None if x is None or y is None else (x, y)
                    xyz = (fix.x, fix.y, fix.z)
                    self._pending["fix"] = _Pending(fix.t_us, value, "nan", xyz)
            elif isinstance(msg, Heartbeat):
                self.jetson_hb_us = now
                self.heartbeats["jetson"] = HeartbeatState(now)
            elif isinstance(msg, CommandLong):
                # handled after every input of this tick is in (an arm checks freshness)
                self.pending_commands.append((msg, rec.system_id, rec.component_id))
        return len(data)

    def _reference_in(self, now: int, ref: Reference) -> None:
        x, y, z = _mm(ref.x), _mm(ref.y), _mm(ref.z)
        value = None if x is None or y is None or z is None else (x, y, z)
        if value is not None and not all(
            math.isfinite(v) for v in (ref.theta, ref.u, ref.r, ref.w, ref.u_dot, ref.w_dot)
        ):
            value = None
        s, verdict = sample_step(
            self.limits.reference,
            self.samples["reference"],
            value,
            t_us=ref.t_us,
            now_us=now,
            predicted=None,
        )
        self.samples["reference"] = s
        if verdict is not None:
            self.counters.refused["reference"] += 1
            self.detect(verdict, "reference")
            return
        self.refs = [*self.refs[-1:], ref]
        self.ref_rx_us = now

    def _drain_can(self) -> int:
        n = 0
        while (frame := self.can.recv()) is not None:
            n += 1
            d = self.can_rx.feed(frame)
            if d is None:
                self._dropped_can(frame)
                continue
            if d.name == "IMU_YAW":  # the yaw rate is judged with the yaw, and kept with it
                yaw = (d.raw["Yaw"],)
                self._pending["yaw"] = _Pending(d.timestamp_us, yaw, rate=d.raw["YawRate"])
            elif d.name == "DEPTH":
                self._pending["depth"] = _Pending(d.timestamp_us, (d.raw["Depth"],))
            elif d.name == "DVL_VEL":
                vel = (d.raw["Surge"], d.raw["Heave"])
                self._pending[VELOCITY] = _Pending(d.timestamp_us, vel)
            else:
                node = NODE_HEARTBEATS[d.name]
                self.heartbeats[node] = heartbeat_received(
                    self.heartbeats[node], d.timestamp_us, d.raw["State"], d.raw["FaultFlags"]
                )
                if node == "act" and d.raw["FaultFlags"] & ACT_FLAG_AUTH_FAILED:
                    self.detect("auth", "act")  # it refused commands not from us
        return n

    def _dropped_can(self, frame: CanFrame) -> None:
        """A sensor frame with a valid E2E but a value outside its field: the node's invalid
        marker (no reading: "nan") or an out-of-range value ("range")."""
        entry = self._sensor_frames.get(frame.arbitration_id)
        if entry is None:
            return
        message, name, values = entry
        out = self.can_rx.counters(message).out_of_range
        if out == self._range_drops[message]:
            return  # dropped for its DLC, CRC or counter: a link fault, not a reading
        self._range_drops[message] = out
        raw = self._layouts[frame.arbitration_id].unpack(frame.data)
        check = "nan" if any(raw[i] in markers for i, markers in values) else "range"
        self._pending[name] = _Pending(frame.timestamp_us, None, check)

    def _ages(self, now: int) -> tuple[int | None, int | None, int | None, int | None]:
        # the reference in use: how far behind now its validity time is (the Jetson sends each
        # sample one tick ahead, so a healthy stream gives the STM32's tick phase)
        ref = self._current_reference(now)
        ref_age = None if ref is None else max(0, now - ref.t_us)
        return (
            ref_age,
            None if self.fix_us is None else now - self.fix_us,
            None if self.yaw_us is None else now - self.yaw_us,
            None if self.z_us is None else now - self.z_us,
        )

    def _input_ages(self, now: int) -> tuple[int | None, ...]:
        """The ages of AGED_INPUTS: the four of a TickReport, then the DVL's (time since
        its frame arrived)."""
        return (*self._ages(now), None if self.vel_us is None else now - self.vel_us)

    def _current_reference(self, now: int) -> Reference | None:
        due = [r for r in self.refs if r.t_us <= now]
        return due[-1] if due else (self.refs[0] if self.refs else None)

    # --- judging the samples -------------------------------------------------------------

    def _judge(self, name: str, now: int, predicted: tuple[int, ...] | None) -> bool:
        """Judge this tick's newest sample of ``name``; True when one was accepted."""
        pending = self._pending[name]
        self._pending[name] = None
        s = self.samples[name]
        if pending is None:
            self.samples[name] = missed_step(s)
            return False
        lim = getattr(self.limits, name)
        verdict: str | None
        if pending.value is None:  # refused by its decoder
            s, verdict = refused_step(s), pending.check
        else:
            s, verdict = sample_step(
                lim, s, pending.value, t_us=pending.t_us, now_us=now, predicted=predicted
            )
        self.samples[name] = s
        if verdict is None:
            return True
        self.counters.refused[name] += 1
        if self.lost[name]:
            return False  # a lost input's refusals are counted, not reported again
        self.detect(verdict, name)
        if s.refused_run >= self.limits.refused_run_lost:
            self.detect("lost", name)
        return False

    def _judge_inputs(self, now: int) -> Prediction | None:
        """Judge every new sample against the observer's prediction; store the accepted."""
        pred = predict(self.control) if self.state in CONTROL_STATES else None
        ref = self._current_reference(now)
        tracking = self.state is State.TRACKING and ref is not None
        # the fix (x, y in mm) against the last position advanced by the surge observer
        fix_pending = self._pending["fix"]
        # (not while the surge channel is at rest in DEGRADED: it predicts no motion then)
        surge_rests = self.state is State.DEGRADED and (self.lost["fix"] or self.lost["yaw"])
        px, py = (None, None) if pred is None or surge_rests else (_mm(pred.x), _mm(pred.y))
        ok = self._judge("fix", now, (px, py) if px is not None and py is not None else None)
        if ok and fix_pending is not None and fix_pending.fix is not None:
            x, y, z = fix_pending.fix  # the values as they came (judged in mm)
            self.fix, self.fix_z, self.fix_us = (x, y), z, fix_pending.t_us
            assert fix_pending.value is not None
            expected = round(abs(ref.u) * CONTROL_PERIOD_US * 1e-6 * MM_PER_M) if ref else 0
            self._stuck("fix", fix_pending.value, expected if tracking else 0)
        self._accepted["fix"] = ok
        # the yaw (1e-4 rad) against the yaw observer's θ̂, wrapped
        yaw_pending = self._pending["yaw"]
        p_yaw = None if pred is None else (round(_wrap_pi(pred.theta) / YAW_LSB_RAD),)
        ok = self._judge("yaw", now, p_yaw)
        if ok and yaw_pending is not None and yaw_pending.value is not None:
            raw = yaw_pending.value[0]
            self.yaw, self.yaw_us = raw * YAW_LSB_RAD, yaw_pending.t_us
            self.yaw_rate = yaw_pending.rate * YAW_RATE_LSB_RAD_S
            expected = round(abs(ref.r) * CONTROL_PERIOD_US * 1e-6 / YAW_LSB_RAD) if ref else 0
            self._stuck("yaw", (raw,), expected if tracking else 0)
        self._accepted["yaw"] = ok
        # the depth (0.1 mm, positive down) against the heave observer's ẑ, and the fix's z
        depth_pending = self._pending["depth"]
        p_depth = None if pred is None else (round(-pred.z / DEPTH_LSB_M),)
        ok = self._judge("depth", now, p_depth)
        if ok and depth_pending is not None and depth_pending.value is not None:
            raw = depth_pending.value[0]
            self.z, self.z_us = -raw * DEPTH_LSB_M, depth_pending.t_us
            expected = round(abs(ref.w) * CONTROL_PERIOD_US * 1e-6 / DEPTH_LSB_M) if ref else 0
            self._stuck("depth", (raw,), expected if tracking else 0)
            fix_depth = None if self.fix_z is None else _raw(-self.fix_z, DEPTH_LSB_M)
            fix_fresh = self.fix_us is not None and now - self.fix_us <= self.config.stale_us[1]
            if fix_depth is not None and fix_fresh and not self.lost["fix"]:
                self.depth_fix, disagree = agree_step(
                    self.limits.depth_fix, self.depth_fix, raw, fix_depth
                )
                if disagree and not self.lost["depth"]:
                    self.detect("cross_check", "depth")
        self._accepted["depth"] = ok
        # the DVL's u, w (0.1 mm/s): plausibility only, no observer predicts them
        vel_pending = self._pending[VELOCITY]
        ok = self._judge(VELOCITY, now, None)
        if ok and vel_pending is not None and vel_pending.value is not None:
            u_raw, w_raw = vel_pending.value
            self.vel = (u_raw * VELOCITY_LSB_M_S, w_raw * VELOCITY_LSB_M_S)
            self.vel_us = vel_pending.t_us
        self._accepted[VELOCITY] = ok
        return pred

    def _stuck(self, name: str, value: tuple[int, ...], expected: int) -> None:
        """The stuck check of an accepted sample (``expected``: the reference's motion of
        it since the last sample, in its raw unit; 0 when nothing asks it to move)."""
        lim = getattr(self.limits, f"{name}_stuck")
        self.stuck[name], stuck = stuck_step(lim, self.stuck[name], value, expected)
        if stuck and not self.lost[name]:
            self.detect("stuck", name)

    def _clear_lost(self, ages: tuple[int | None, ...]) -> None:
        """In BOOT, a lost input healthy again for a while is cleared (and reported);
        ``ages`` per AGED_INPUTS."""
        for i, name in enumerate((*SENSOR_INPUTS, VELOCITY), 1):
            age = ages[i]
            if (
                self.lost[name]
                and self.samples[name].accepted_run >= self.limits.accepted_run_cleared
                and age is not None
                and age <= self._stale_us[i]
            ):
                self.lost[name] = False
                self.detect("cleared", name)

    # --- freshness, nodes, state ---------------------------------------------------------

    def _watch_freshness(self, now: int, ages: tuple[int | None, ...]) -> None:
        """Count and report the stale and the lost inputs; ``ages`` per AGED_INPUTS."""
        c = self.counters
        counting = self.state is not State.BOOT or now >= self._grace_end()
        for i, (name, age) in enumerate(zip(AGED_INPUTS, ages, strict=True)):
            if name == "reference" and self.state is State.BOOT:
                continue  # the reference stream only matters once armed
            if not counting or (age is not None and age <= self._stale_us[i]):
                if name == "reference":
                    self.ref_lost = False
                continue
            c.stale[name] += 1
            if name == "reference" and self.state not in ARMED_STATES:
                continue  # FAILSAFE: the Jetson's silence is already answered
            if self.lost.get(name, False):
                continue  # a lost input's age is counted, not reported again
            self.detect("stale", name)
            if age is None or age > self._lost_us[i]:
                if name == "reference":
                    if self.state in CONTROL_STATES:
                        self.detect("lost", "reference")
                elif not self.lost[name]:
                    self.detect("lost", name)

    def _grace_end(self) -> int:
        return self._origin_us + self.config.boot_grace_us

    def _watch_nodes(self, now: int) -> None:
        lim = self.limits
        for node, hb in self.heartbeats.items():
            timeout = lim.node_heartbeat_timeout_us
            if node == "jetson":
                timeout = lim.jetson_heartbeat_timeout_us
            silent = heartbeat_silent(hb, now, timeout, self._origin_us)
            silent = silent and now >= self._grace_end()
            faulty = heartbeat_faulty(hb, lim.act_safe_heartbeats if node == "act" else 0)
            bad = silent or faulty
            if bad:
                self.detect("heartbeat", node)
                sensor = NODE_INPUT.get(node)
                if faulty and sensor is not None and not self.lost[sensor]:
                    self.detect("lost", sensor)  # the node says its sensor failed
            elif self.node_bad[node]:
                self.detect("cleared", node)
            self.node_bad[node] = bad

    def _update_state(self, now: int) -> None:
        """The state machine's fault transitions (docs/firmware_app.md)."""
        if self.state not in ARMED_STATES:
            return
        depth_source = not self.lost["depth"] or not self.lost["fix"]
        any_lost = any(self.lost[n] for n in SENSOR_INPUTS)  # the DVL: counted and flagged
        # the BSC baseline has no observer to stand in for the DVL's u, w or the IMU's r:
        # without them its inner loop (Eq. 34) would run on frozen values
        no_velocities = self.config.velocity_required and (self.lost[VELOCITY] or self.lost["yaw"])
        if (
            self.node_bad["act"]
            or (self.state in CONTROL_STATES and self.ref_lost)
            or not depth_source
            or no_velocities
            or (self.state is State.ARMED and any_lost)
        ):
            self.state = State.FAILSAFE
            self.control = None
            self.hold = None
            self.counters.failsafe_entries += 1
        elif self.state is State.TRACKING and any_lost:
            self.state = State.DEGRADED
            self.counters.degraded_entries += 1
            ref = self._current_reference(now)
            z = ref.z if ref is not None else (self.z or 0.0)
            theta = ref.theta if ref is not None else (self.yaw or 0.0)
            self.hold = (z, theta)

    # --- commands ------------------------------------------------------------------------

    def _inputs_healthy(self, ages: tuple[int | None, ...]) -> bool:
        # the reference stream may start after arming: fix, yaw and depth (and the DVL for
        # a law that needs it) must be fresh, not lost and their last sample accepted; the
        # actuator node heard and well (``ages`` per AGED_INPUTS)
        for i, name in enumerate((*SENSOR_INPUTS, VELOCITY), 1):
            if name == VELOCITY and not self.config.velocity_required:
                continue
            age = ages[i]
            if age is None or age > self._stale_us[i] or self.lost[name]:
                return False
            if self.samples[name].refused_run:
                return False
        return self.heartbeats["act"].last_us is not None and not self.node_bad["act"]

    def _command(self, cmd: CommandLong, sysid: int, compid: int) -> None:
        self.counters.commands += 1
        result = mavlink2.MAV_RESULT_UNSUPPORTED
        param2 = 0
        arm = cmd.arm_request
        mode = cmd.mode_request
        if arm is True:
            if self.state is State.BOOT and self._inputs_healthy(
                self._input_ages(self.clock.micros())
            ):
                self.state = State.ARMED
                result = mavlink2.MAV_RESULT_ACCEPTED
            elif self.state in ARMED_STATES:
                result = mavlink2.MAV_RESULT_ACCEPTED  # already armed
            else:
                self.counters.arm_refused += 1
                result = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
                param2 = int(self.state)  # FAILSAFE: disarm first; BOOT: inputs not healthy
        elif arm is False:
            self.state = State.BOOT
            self.control = None
            self.hold = None
            self.ref_lost = False
            self.samples["reference"] = SampleState()  # a new reference stream may start
            result = mavlink2.MAV_RESULT_ACCEPTED
        elif mode is not None:
            result = (
                mavlink2.MAV_RESULT_ACCEPTED
                if mode == MODE_TRACKING
                else mavlink2.MAV_RESULT_DENIED
            )
        self.pending_acks.append(
            CommandAck(cmd.command, result, sysid, compid, result_param2=param2)
        )

    # --- the tick ------------------------------------------------------------------------

    def tick(self) -> TickReport:
        """One 20 ms control tick."""
        now = self.clock.micros()
        self._start_tick(now)
        n_uart = self._drain_uart(now)
        n_can = self._drain_can()
        pred = self._judge_inputs(now)
        for cmd, sysid, compid in self.pending_commands:
            self._command(cmd, sysid, compid)
        self.pending_commands.clear()
        ages = self._ages(now)
        aged = self._input_ages(now)
        self.counters.ticks += 1
        self._watch_freshness(now, aged)
        self._watch_nodes(now)
        if self.state is State.BOOT:
            self._clear_lost(aged)
        self._update_state(now)
        ref = self._current_reference(now)
        if self.state is State.ARMED and ages[0] is not None and ages[0] <= self.config.stale_us[0]:
            self.state = State.TRACKING
            self.control = self.control_factory()
            pred = None  # a fresh law: no prediction yet

        meas: Measurement | None = None
        result: TickResult | None = None
        law_ref = ref
        if self.state in CONTROL_STATES and ref is not None and self.control is not None:
            meas = self._measurement(now, pred)
            degraded = self.state is State.DEGRADED and self.hold is not None
            if degraded and self.hold is not None:
                z_hold, theta_hold = self.hold
                theta = pred.theta if self.lost["yaw"] and pred is not None else theta_hold
                law_ref = hold_reference(now, meas.x, meas.y, z_hold, theta)
                self._rest_lost_channels()
            else:
                law_ref = ref
            result = self.control.tick(meas, law_ref)
            if degraded:
                self._rest_lost_channels()
            self.pulses = result.pulses_us if result.pulses_us is not None else failsafe_pulses()
            o = result.control
            if o.tau_u != o.tau_u_cmd or o.tau_w != o.tau_w_cmd or o.tau_r != o.tau_r_cmd:
                self.counters.saturated_ticks += 1
            self._meas_xy = (meas.x, meas.y)
        else:
            self.pulses = failsafe_pulses()
            self._meas_xy = None
        self.last_result = result
        self._outputs(now, result)
        self._end_tick(now)
        if now - self._stored_us >= NV_WRITE_PERIOD_US:
            self.store_signing_time()
        self.tick_index += 1
        detections, self._tick_detections = tuple(self._tick_detections), []  # this tick's
        return TickReport(
            now, self.state, ages, meas, law_ref, result, self.pulses, n_uart, n_can, detections,
        )  # fmt: skip

    def _rest_lost_channels(self) -> None:
        """DEGRADED: the observer channels of the lost inputs at rest, so the law commands
        no surge without the fix or the heading, and no yaw moment without the heading."""
        yaw_lost = self.lost["yaw"]
        rest_channels(self.control, surge=self.lost["fix"] or yaw_lost, yaw=yaw_lost)

    def _measurement(self, now: int, pred: Prediction | None) -> Measurement:
        """This tick's measurement for the law: each accepted new sample, else the
        observer's prediction (a refused, missing or lost input), else the last sample.
        Without the heading the position is not used either (it enters in the body frame).
        Each observer channel's gap (the ticks it was fed its prediction before this
        measured sample) goes with it."""
        acc, lost = self._accepted, self.lost
        assert self.fix is not None and self.yaw is not None and self.z is not None
        predicted = [False, False, False]  # surge, yaw, heave
        if acc["fix"] and not lost["fix"] and not lost["yaw"]:
            x, y = self.fix
        elif pred is not None:
            x, y = pred.x, pred.y
            predicted[0] = True
        else:
            x, y = self.fix
        if acc["yaw"] and not lost["yaw"]:
            yaw = self.yaw
        elif pred is not None:
            yaw = _wrap_pi(pred.theta)
            predicted[1] = True
        else:
            yaw = self.yaw
        if acc["depth"] and not lost["depth"]:
            z = self.z
        elif lost["depth"] and acc["fix"] and not lost["fix"] and self.fix_z is not None:
            z = self.fix_z  # the fix's z stands in for a lost depth sensor
        elif pred is not None:
            z = pred.z
            predicted[2] = True
        else:
            z = self.z
        gaps = self._gaps(predicted, pred is not None)
        # the velocities (the BSC baseline's feedback; the LESO laws ignore them): the last
        # accepted samples, held — no observer stands in, and the state machine fails safe
        # when a law that needs them has lost them
        u, w = self.vel if self.vel is not None else (0.0, 0.0)
        return Measurement(now, x, y, z, yaw, u, self.yaw_rate, w, gaps)

    def _gaps(self, predicted: list[bool], observing: bool) -> tuple[int, int, int]:
        """Each channel's missed ticks before this sample (0 for a predicted sample), and
        the runs counted on; no prediction (a fresh law, no observer): no runs."""
        missed = self._missed
        gaps = [0, 0, 0]
        for i in range(3):
            if not observing:
                missed[i] = 0
            elif predicted[i]:
                missed[i] += 1
            else:
                gaps[i], missed[i] = missed[i], 0
        return gaps[0], gaps[1], gaps[2]

    def _start_tick(self, now: int) -> None:
        if not self._booted:
            self._booted = True
            if now > self.limits.reset_after_us:  # booted late in the run: after a reset
                self._origin_us = now
                self.detect("reset", "stm32")
        self.timing, missed, expired = tick_start_step(self.limits.timing, self.timing, now)
        if missed:
            self.counters.overruns += 1
            self.detect("overrun", "stm32")
        if expired:
            self.detect("watchdog", "stm32")

    def _end_tick(self, start: int) -> None:
        end = self.clock.micros()
        self.timing, over = tick_end_step(self.limits.timing, self.timing, start, end)
        if over:
            self.counters.overruns += 1
            self.detect("overrun", "stm32")

    # --- outputs -------------------------------------------------------------------------

    def _can_send(self, name: str, raw: dict[str, int] | list[int]) -> tuple[int, bytes]:
        fid, data = self.can_tx.frame(name, raw)
        if not self.can.send(fid, data):
            self.counters.can_tx_dropped += 1
        return fid, data

    def _outputs(self, now: int, result: TickResult | None) -> None:
        self.pwm.write_all(self.pulses)
        self.pwm.push()
        commands = self.can_tx.pwm_frames(self.pulses)  # authenticated by PWM_AUTH below
        for fid, data in commands:
            if not self.can.send(fid, data):
                self.counters.can_tx_dropped += 1
        if self.config.send_tau_frame:
            if result is not None:
                a = result.applied
                raw = [
                    _sat(round(a.tau_u / TAU_FORCE_LSB_N), 15),
                    _sat(round(a.tau_w / TAU_HEAVE_LSB_N), 19),
                    _sat(round(a.tau_r / TAU_MOMENT_LSB_NM), 15),
                ]
            else:
                raw = [0, 0, 0]
            commands.append(self._can_send("TAU_ACHIEVED", raw))
        # the tick's actuator commands, authenticated: the actuator node applies them only
        # when this verifies (protocols.secoc)
        self._can_send("PWM_AUTH", self.pwm_auth.auth_raw(commands, now))
        if self.tick_index % HEARTBEAT_PERIOD_TICKS == 0:
            self._can_send(
                "STM32_HB",
                {
                    "State": NODE_STATE[self.state],
                    "FaultFlags": self._fault_flags(),
                    "RxErrors": min(0xFFFF, self.can_rx.totals().dropped),
                },
            )
        self._telemetry(now, result)

    def _faulted(self) -> bool:
        return any(self.lost.values()) or self.node_bad["act"]

    def _fault_flags(self) -> int:
        ages = self._input_ages(self.clock.micros())
        stale = any(a is None or a > lim for a, lim in zip(ages, self._stale_us, strict=True))
        return (
            (FAULT_FLAG_STALE if stale else 0)
            | (FAULT_FLAG_SATURATED if self.counters.saturated_ticks else 0)
            | (FAULT_FLAG_FAULT if self._faulted() else 0)
        )

    def _telemetry(self, now: int, result: TickResult | None) -> None:
        k = self.tick_index
        frames: list[bytes] = []
        for key, event, period, phase in self._telemetry_table:
            if key == budget.COMMAND_ACK:
                while self.pending_acks:
                    frames.append(self.tx.encode(self.pending_acks.pop(0), now))
                continue
            if event or k % period != phase:
                continue
            frames.extend(self._encode(key, now, result))
        data = b"".join(frames)
        if data:
            sent = self.uart.write(data)
            self.counters.uart_tx_dropped += len(data) - sent

    def _encode(self, key: str, now: int, result: TickResult | None) -> list[bytes]:
        o = result.control if result is not None else None
        if key == budget.HEARTBEAT:
            armed = self.state in ARMED_STATES
            status = {
                State.BOOT: mavlink2.MAV_STATE_STANDBY,
                State.ARMED: mavlink2.MAV_STATE_ACTIVE,
                State.TRACKING: mavlink2.MAV_STATE_ACTIVE,
                State.FAILSAFE: mavlink2.MAV_STATE_CRITICAL,
                State.DEGRADED: mavlink2.MAV_STATE_CRITICAL,
            }[self.state]
            hb = Heartbeat(
                type=mavlink2.MAV_TYPE_SUBMARINE,
                autopilot=mavlink2.MAV_AUTOPILOT_GENERIC,
                base_mode=mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0),
                custom_mode=int(self.state),
                system_status=status,
            )
            return [self.tx.encode(hb, now)]
        if key == budget.ATTITUDE:
            theta = o.theta if o is not None else (self.yaw or 0.0)
            r = o.z2r if o is not None else 0.0
            return [self.tx.encode(attitude_from_yaw(YawEstimate(now, theta, r)), now)]
        if key == budget.LOCAL_POSITION:
            if o is None or self._meas_xy is None:
                return []
            est = StateEstimate(
                now,
                self._meas_xy[0],
                self._meas_xy[1],
                o.z1w,
                o.z2u * math.cos(o.theta),
                o.z2u * math.sin(o.theta),
                o.z2w,
            )
            return [self.tx.encode(local_position_from_estimate(est), now)]
        if key.startswith("SERVO_OUTPUT_RAW"):
            port0, port1 = servo_outputs_from_pulses(now, self.pulses)
            return [self.tx.encode(port0 if key.endswith("0") else port1, now)]
        if key == budget.LESO_DEBUG:
            if o is None:
                return []
            return [
                self.tx.encode(
                    debug_vect_from_disturbance(LesoDisturbance(now, o.z3u, o.z3r, o.z3w)), now
                )
            ]
        if key == budget.SYS_STATUS:
            return [self.tx.encode(sys_status_from_health(self.health()), now)]
        return []

    def input_ok(self, name: str) -> bool:
        """``name`` (fix, yaw, depth, velocity) fresh, not lost and its last sample
        accepted."""
        i = AGED_INPUTS.index(name)
        age = self._input_ages(self.clock.micros())[i]
        return (
            age is not None
            and age <= self._stale_us[i]
            and not self.lost[name]
            and self.samples[name].refused_run == 0
        )

    def health(self) -> HealthReport:
        """Health and fault counters as SYS_STATUS reports them."""
        rxc = self.rx.counters
        return HealthReport(
            load_permille=0,
            uart_drop_rate_cpct=min(
                10_000, 10_000 * rxc.dropped // max(1, rxc.frames_ok + rxc.dropped)
            ),
            uart_rx_dropped=rxc.dropped,
            can_rx_dropped=self.can_rx.totals().dropped + self.can_rx.unknown_id,
            stale_inputs=sum(self.counters.stale.values()),
            saturations=self.counters.saturated_ticks,
            failsafe_entries=self.counters.failsafe_entries,
            imu_ok=self.input_ok("yaw"),
            depth_ok=self.input_ok("depth"),
            fix_ok=self.input_ok("fix"),
            actuators_ok=self.heartbeats["act"].last_us is not None and not self.node_bad["act"],
            control_enabled=self.state in CONTROL_STATES,
        )


def _sat(raw: int, bits: int) -> int:
    """``raw`` saturated to a signed field of ``bits`` + 1 bits (the DBC's raw range)."""
    top = (1 << bits) - 1
    return max(-top - 1, min(top, raw))


__all__ = [
    "CHECKS",
    "JETSON_COMPONENT_ID",
    "SUBJECTS",
    "AppConfig",
    "AppCounters",
    "Detection",
    "FirmwareApp",
    "State",
    "TickReport",
    "failsafe_pulses",
    "hold_reference",
    "reference_from_wire",
]
