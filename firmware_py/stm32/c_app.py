"""The C firmware app in the loop: ``firmware_c/src/app.c`` through ctypes, on the Python HAL.

``firmware = "c"`` runs the WHOLE STM32 application in C: the state machine with its fault
detection, the MAVLink receiver and encoder (mavgen's C library, the project's signing
rules), the CAN receive rules and authenticated PWM frames (cantools' generated codec), the
telemetry schedule and the control law. :class:`CFirmwareApp` presents it with the
interface of :class:`~firmware_py.stm32.app.FirmwareApp` (``tick() -> TickReport``, the
counters, the detections, the receivers' counters and listeners), so every mode that
builds a firmware app runs it unchanged.

The HAL stays Python's: the C tick calls the ports through C function pointers
(``tasr_hal_t``: clock, UART, CAN, PWM, persistent storage), in exactly the order and as
often as the Python app does, so a port that records or a clock that stretches a tick sees
the same calls. A port that raises inside a call has its exception held and raised again
once the C tick returns (ctypes cannot carry it through C).

The app's configuration reaches C as data (``tasr_app_config_t``, flash constants on the
board): :class:`~firmware_py.stm32.app.AppConfig`, the health thresholds, app.py's module
constants, the DBC's layouts and the law's integer constants. This module checks, when it
builds that configuration, that app.py, health.py and the DBC still have the shape the C
app implements, and says what changed when they do not.

The laws the C app starts are mirrored by the objects ``control_factory`` makes (a
:class:`~firmware_py.stm32.c_law.CControlLaw` or :class:`~firmware_py.stm32.c_law.
CControlChain`): each tick the C law runs, its mirror takes the C state and outputs and does
the telemetry at the edge (the arc length unwrapped for recording, the chain's demand
against capacity), so a watcher of ``control_factory`` sees the laws it would see with the
Python app.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.errors import ParameterError
from firmware_py.signals import Measurement, Reference
from firmware_py.stm32 import app as app_spec
from firmware_py.stm32 import health as health_spec
from firmware_py.stm32.allocation import BranchState
from firmware_py.stm32.app import AppConfig, AppCounters, Detection, State, TickReport
from firmware_py.stm32.binding import FixedControlLaw, wrench_from_q
from firmware_py.stm32.c_law import (
    CControlChain,
    CControlLaw,
    CFirmwareError,
    ChainParams,
    ChainState,
    ControlOut,
    _result,
    alloc_params_c,
    i32,
    i64,
    law_params_c,
    load_library,
    out_from_c,
    pwm_params_c,
    state_from_c,
    u32,
)
from firmware_py.stm32.chain import FixedControlChain
from firmware_py.stm32.hal import Hal
from firmware_py.stm32.health import HealthParams, SampleLimits
from firmware_py.tick import TickFirmware, TickResult
from protocols import budget
from protocols.can_codec import (
    CanRxCounters,
    DecodedCanFrame,
    load_database,
)
from protocols.mavlink_codec import (
    DEFAULT_SIGNED,
    LINK_MESSAGES,
    STM32_FUTURE_WINDOW,
    Direction,
    MavlinkRxCounters,
    Received,
)
from protocols.mavlink_messages import DEFAULT_LIMITS, MavMessage
from protocols.secoc import AUTH_FRAME

u8 = ctypes.c_uint8
u16 = ctypes.c_uint16
u64 = ctypes.c_uint64
f64 = ctypes.c_double

N_INPUTS = 4  # a report's ages (app.INPUTS)
N_AGED = 5  # and the DVL's (app.AGED_INPUTS)
MAX_VALUES = 2  # value signals of one sensor frame
MAX_TELEMETRY = 16
CAN_MAX_RX_IDS = 8
CAN_PWM_FRAMES = 5
CAN_MAX_TX_IDS = 16
PWM_CHANNELS = 18
MAV_KEY_LEN = 32
MAV_READ_MAX = 4096  # [B] one UART read (SerialPort.read's default)
N_MAV_COUNTERS = 15
N_CAN_COUNTERS = 9
N_MAV_TX = 7
NV_READ_MAX = 64  # [B] the storage record buffer (the signing time's record is 8 B)

# --- what the C app implements of app.py (checked against it when a config is made) ---------

C_INPUTS = ("reference", "fix", "yaw", "depth")
C_AGED_INPUTS = (*C_INPUTS, "velocity")
C_NODE_HEARTBEATS = {
    "ACT_HB": "act", "IMU_HB": "imu", "DEPTH_HB": "depth_node", "DVL_HB": "dvl_node",
}  # fmt: skip
C_NODE_INPUT = {"imu": "yaw", "depth_node": "depth", "dvl_node": "velocity"}
C_NODES = ("act", "imu", "depth_node", "dvl_node", "jetson")  # TASR_NODE_*
C_SENSOR_FRAMES = {
    "IMU_YAW": ("yaw", ("Yaw", "YawRate")),
    "DEPTH": ("depth", ("Depth",)),
    "DVL_VEL": ("velocity", ("Surge", "Heave")),
}
C_CAN_RX_MESSAGES = ("IMU_YAW", "DEPTH", "DVL_VEL", "ACT_HB", "IMU_HB", "DEPTH_HB", "DVL_HB")
ROLES = {"yaw": 0, "depth": 1, "velocity": 2}  # tasr_can_role_t of the sensor frames
ROLE_HEARTBEAT = 3
C_APP_CONFIG_FIELDS = frozenset(
    {
        "stale_us", "failsafe_us", "velocity_stale_us", "velocity_failsafe_us",
        "velocity_required", "boot_grace_us", "telemetry_profile", "signing",
        "send_tau_frame", "health", "session_start", "pwm_key",
    }
)  # fmt: skip
# the Jetson -> STM32 messages (tasr_mav_rx_msg_t) and the STM32 -> Jetson ones
# (tasr_mav_tx_msg_t), in the C enums' order
C_RX_MESSAGES = (
    "HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "VISION_POSITION_ESTIMATE", "COMMAND_LONG",
)  # fmt: skip
C_TX_MESSAGES = (
    "HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "SERVO_OUTPUT_RAW", "SYS_STATUS",
    "DEBUG_VECT", "COMMAND_ACK",
)  # fmt: skip
TELEMETRY_KEYS = {
    budget.COMMAND_ACK: 0,
    budget.HEARTBEAT: 1,
    budget.ATTITUDE: 2,
    budget.LOCAL_POSITION: 3,
    budget.SERVO_PORT0: 4,
    budget.SERVO_PORT1: 5,
    budget.LESO_DEBUG: 6,
    budget.SYS_STATUS: 7,
}
SUBJECT_INDEX = {name: i for i, name in enumerate(health_spec.SUBJECTS)}
MAV_COUNTER_NAMES = tuple(f.name for f in dataclasses.fields(MavlinkRxCounters))
CAN_COUNTER_NAMES = tuple(f.name for f in dataclasses.fields(CanRxCounters))


# --------------------------------------------------------------------------------------
# The C structs (firmware_c/include/tasr/*.h), field for field
# --------------------------------------------------------------------------------------


def _fields(ctype: Any, *names: str) -> list[tuple[str, Any]]:
    return [(n, ctype) for n in names]


class SampleLimitsC(ctypes.Structure):
    """tasr_sample_limits_t"""

    _fields_ = _fields(i64, *(f.name for f in dataclasses.fields(SampleLimits)))


class StuckLimitsC(ctypes.Structure):
    """tasr_stuck_limits_t"""

    _fields_ = _fields(i64, "repeats", "expected")


class AgreeLimitsC(ctypes.Structure):
    """tasr_agree_limits_t"""

    _fields_ = _fields(i64, "tolerance", "samples")


class TimingLimitsC(ctypes.Structure):
    """tasr_timing_limits_t"""

    _fields_ = _fields(i64, "budget_us", "gap_us", "watchdog_us")


class HealthParamsC(ctypes.Structure):
    """tasr_health_params_t"""

    _fields_ = [
        ("fix", SampleLimitsC),
        ("yaw", SampleLimitsC),
        ("depth", SampleLimitsC),
        ("velocity", SampleLimitsC),
        ("reference", SampleLimitsC),
        ("yaw_stuck", StuckLimitsC),
        ("depth_stuck", StuckLimitsC),
        ("fix_stuck", StuckLimitsC),
        ("depth_fix", AgreeLimitsC),
        *_fields(
            i64,
            "refused_run_lost",
            "accepted_run_cleared",
            "node_heartbeat_timeout_us",
            "act_safe_heartbeats",
            "jetson_heartbeat_timeout_us",
        ),
        ("timing", TimingLimitsC),
        ("reset_after_us", i64),
    ]


class MavLimitsC(ctypes.Structure):
    """tasr_mav_limits_t"""

    _fields_ = _fields(f64, "position_m", "velocity_m_s", "accel_m_s2", "yaw_rad", "yaw_rate_rad_s")


class TmRowC(ctypes.Structure):
    """tasr_tm_row_t"""

    _fields_ = _fields(i32, "key", "event", "period_ticks", "phase_tick")


class CanRxEntryC(ctypes.Structure):
    """tasr_can_rx_entry_t"""

    _fields_ = [
        ("frame_id", u32),
        *_fields(i32, "role", "node", "subject", "n_values"),
        ("value_index", i32 * MAX_VALUES),
        ("flags_index", i32),
        ("markers", (i64 * 2) * MAX_VALUES),
    ]


class AppConfigC(ctypes.Structure):
    """tasr_app_config_t"""

    _fields_ = [
        ("stale_us", i64 * N_INPUTS),
        ("failsafe_us", i64 * N_INPUTS),
        ("velocity_stale_us", i64),
        ("velocity_failsafe_us", i64),
        ("velocity_required", i32),
        ("boot_grace_us", i64),
        ("n_telemetry", i32),
        ("telemetry", TmRowC * MAX_TELEMETRY),
        ("signing", i32),
        ("signing_key", u8 * MAV_KEY_LEN),
        ("signing_link_id", i32),
        ("rx_require_signed", u32),
        ("tx_signed", u32),
        ("future_window", i64),
        ("limits", MavLimitsC),
        ("send_tau_frame", i32),
        ("health", HealthParamsC),
        ("session_start", i64),
        ("pwm_key", u8 * MAV_KEY_LEN),
        *_fields(
            f64,
            "yaw_lsb_rad",
            "yaw_rate_lsb_rad_s",
            "depth_lsb_m",
            "velocity_lsb_m_s",
            "mm_per_m",
            "tau_force_lsb_n",
            "tau_heave_lsb_n",
            "tau_moment_lsb_nm",
        ),
        ("nv_write_period_us", i64),
        ("heartbeat_period_ticks", i32),
        ("n_can_rx", i32),
        ("can_rx", CanRxEntryC * CAN_MAX_RX_IDS),
        ("pwm_frame_ids", u32 * CAN_PWM_FRAMES),
        ("pwm_n_channels", i32 * CAN_PWM_FRAMES),
        ("pwm_channels", (i32 * 4) * CAN_PWM_FRAMES),
        ("tau_frame_id", u32),
        ("auth_frame_id", u32),
        ("hb_frame_id", u32),
        ("n_authenticated", i32),
        ("authenticated_ids", u32 * CAN_MAX_TX_IDS),
        ("auth_data_id", u16),
        ("failsafe_pulses", u16 * PWM_CHANNELS),
        ("full_chain", i32),
        ("chain", ChainParams),
    ]


class AppCountersC(ctypes.Structure):
    """tasr_app_counters_t"""

    _fields_ = [
        ("ticks", i64),
        ("stale", i64 * N_AGED),
        *_fields(
            i64,
            "failsafe_entries",
            "degraded_entries",
            "arm_refused",
            "commands",
            "saturated_ticks",
            "uart_tx_dropped",
            "can_tx_dropped",
        ),
        ("refused", i64 * N_AGED),
        *_fields(i64, "overruns", "watchdog_resets", "detections"),
    ]


class DetectionC(ctypes.Structure):
    """tasr_detection_t"""

    _fields_ = [("t_us", i64), *_fields(i32, "check", "subject", "state")]


_REF_FIELDS = (
    "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "theta", "u", "r", "w", "u_dot",
    "r_dot", "w_dot",
)  # fmt: skip


class ReferenceC(ctypes.Structure):
    """tasr_reference_t"""

    _fields_ = [("t_us", i64), *_fields(f64, *_REF_FIELDS)]


class BranchC(ctypes.Structure):
    """tasr_branch_state_t"""

    _fields_ = _fields(i32, "upper", "held_ticks")


N_CHECKS = len(health_spec.CHECKS)
N_SUBJECTS = len(health_spec.SUBJECTS)


class AppReportC(ctypes.Structure):
    """tasr_app_report_t"""

    _fields_ = [
        ("t_us", i64),
        ("state", i32),
        ("has_age", i32 * N_INPUTS),
        ("age_us", i64 * N_INPUTS),
        ("has_measurement", i32),
        ("meas", f64 * 7),
        ("gaps", i32 * 3),
        ("has_reference", i32),
        ("reference", ReferenceC),
        ("has_result", i32),
        ("law_started", i32),
        ("out", ControlOut),
        ("applied", i32 * 3),
        ("has_law_pulses", i32),
        ("pulses", u16 * PWM_CHANNELS),
        ("branch_before", BranchC),
        ("branch_after", BranchC),
        ("chain_counters", u32 * 6),
        ("allocation_reduced_ticks", u32),
        ("uart_rx_bytes", i64),
        ("can_rx_frames", i64),
        ("n_detections", i32),
        ("detections", DetectionC * (N_CHECKS * N_SUBJECTS)),
    ]


class CanFrameC(ctypes.Structure):
    """tasr_can_frame_t"""

    _fields_ = [
        ("timestamp_us", u64),
        ("arbitration_id", u32),
        ("dlc", u8),
        ("data", u8 * 8),
    ]


_VP = ctypes.c_void_p
_P8 = ctypes.POINTER(u8)
_PU32 = ctypes.POINTER(u32)
MICROS_FN = ctypes.CFUNCTYPE(u64, _VP)
UART_WRITE_FN = ctypes.CFUNCTYPE(ctypes.c_size_t, _VP, _P8, ctypes.c_size_t)
UART_READ_FN = ctypes.CFUNCTYPE(ctypes.c_size_t, _VP, _P8, ctypes.c_size_t)
CAN_SEND_FN = ctypes.CFUNCTYPE(ctypes.c_int, _VP, u32, _P8, u8)
CAN_RECV_FN = ctypes.CFUNCTYPE(ctypes.c_int, _VP, ctypes.POINTER(CanFrameC))
CAN_FILTERS_FN = ctypes.CFUNCTYPE(None, _VP, _PU32, _PU32, ctypes.c_size_t)
PWM_WRITE_FN = ctypes.CFUNCTYPE(None, _VP, ctypes.c_uint, u16)
PWM_PUSH_FN = ctypes.CFUNCTYPE(None, _VP)
NV_READ_FN = ctypes.CFUNCTYPE(ctypes.c_int, _VP, ctypes.c_char_p, _P8, ctypes.c_size_t)
NV_WRITE_FN = ctypes.CFUNCTYPE(None, _VP, ctypes.c_char_p, _P8, ctypes.c_size_t)
MAV_FRAME_FN = ctypes.CFUNCTYPE(None, _VP, _P8, ctypes.c_int)
CAN_FRAME_FN = ctypes.CFUNCTYPE(
    None, _VP, ctypes.c_int, ctypes.POINTER(CanFrameC), ctypes.c_int, ctypes.c_int
)


class HalC(ctypes.Structure):
    """tasr_hal_t"""

    _fields_ = [
        ("ctx", _VP),
        ("micros", MICROS_FN),
        ("uart_write", UART_WRITE_FN),
        ("uart_read", UART_READ_FN),
        ("can_send", CAN_SEND_FN),
        ("can_recv", CAN_RECV_FN),
        ("can_set_filters", CAN_FILTERS_FN),
        ("pwm_write", PWM_WRITE_FN),
        ("pwm_push", PWM_PUSH_FN),
        ("nv_read", NV_READ_FN),
        ("nv_write", NV_WRITE_FN),
    ]


_SIZES = {
    "app_config": AppConfigC,
    "app_report": AppReportC,
    "app_counters": AppCountersC,
    "hal": HalC,
    "can_frame": CanFrameC,
    "health_params": HealthParamsC,
}
_P = ctypes.POINTER
_SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "tasr_host_app_init": (ctypes.c_int, [_VP, _P(AppConfigC), _P(HalC)]),
    "tasr_host_app_tick": (None, [_VP, _P(HalC)]),
    "tasr_host_app_detect": (ctypes.c_int, [_VP, _P(HalC), ctypes.c_int, ctypes.c_int]),
    "tasr_host_app_store_signing_time": (None, [_VP, _P(HalC)]),
    "tasr_host_app_start_rtc": (None, [_VP, i64, i64]),
    "tasr_host_app_report": (_P(AppReportC), [_VP]),
    "tasr_host_app_counters": (None, [_VP, _P(AppCountersC)]),
    "tasr_host_app_state": (ctypes.c_int, [_VP]),
    "tasr_host_app_mav_counters": (None, [_VP, _PU32]),
    "tasr_host_app_can_counters": (None, [_VP, ctypes.c_int, _PU32]),
    "tasr_host_app_can_other": (None, [_VP, _PU32]),
    "tasr_host_app_tx_saturated": (ctypes.c_int, [_VP, _PU32, _P(i32)]),
    "tasr_host_app_law": (_P(ChainState), [_VP]),
    "tasr_host_app_law_running": (ctypes.c_int, [_VP]),
    "tasr_host_app_last_detection": (None, [_VP, _P(DetectionC)]),
    "tasr_host_app_listen": (None, [_VP, MAV_FRAME_FN, CAN_FRAME_FN, _VP]),
    "tasr_sizeof_app": (ctypes.c_size_t, []),
    "tasr_check_name": (ctypes.c_char_p, [ctypes.c_int]),
    "tasr_subject_name": (ctypes.c_char_p, [ctypes.c_int]),
    "tasr_n_checks": (ctypes.c_int, []),
    "tasr_n_subjects": (ctypes.c_int, []),
}


@functools.cache
def load_app_library() -> ctypes.CDLL:
    """The native library with the app's entry points typed and its structs checked.

    Raises :class:`CFirmwareError` when a mirror is out of date or the C app's checks and
    subjects are not health.py's.
    """
    lib = load_library()
    for name, (restype, argtypes) in _SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype = restype
        fn.argtypes = argtypes
    for name, mirror in _SIZES.items():
        size_fn = getattr(lib, f"tasr_sizeof_{name}")
        size_fn.restype = ctypes.c_size_t
        if size_fn() != ctypes.sizeof(mirror):
            raise CFirmwareError(
                f"struct {name}: {size_fn()} bytes in the library, {ctypes.sizeof(mirror)} in "
                "firmware_py.stm32.c_app (the mirror is out of date)"
            )
    checks = tuple(lib.tasr_check_name(i).decode() for i in range(lib.tasr_n_checks()))
    subjects = tuple(lib.tasr_subject_name(i).decode() for i in range(lib.tasr_n_subjects()))
    if checks != health_spec.CHECKS or subjects != health_spec.SUBJECTS:
        raise CFirmwareError(
            f"the C app's checks {checks} and subjects {subjects} are not health.py's "
            f"{health_spec.CHECKS} and {health_spec.SUBJECTS}: port the change to "
            "firmware_c/src/health.c and app.c"
        )
    return lib


# --------------------------------------------------------------------------------------
# The configuration: Python records → tasr_app_config_t
# --------------------------------------------------------------------------------------


def _changed(what: str, got: object, implemented: object) -> CFirmwareError:
    return CFirmwareError(
        f"{what} is {got!r}, the C app implements {implemented!r}: port the change to "
        "firmware_c/src/app.c (and firmware_py/stm32/c_app.py)"
    )


def check_spec() -> None:
    """Raise :class:`CFirmwareError` naming what of app.py / health.py / the DBC changed
    from what the C app implements."""
    checks: list[tuple[str, object, object]] = [
        ("app.INPUTS", app_spec.INPUTS, C_INPUTS),
        ("app.AGED_INPUTS", app_spec.AGED_INPUTS, C_AGED_INPUTS),
        ("app.NODE_HEARTBEATS", app_spec.NODE_HEARTBEATS, C_NODE_HEARTBEATS),
        ("app.NODE_INPUT", app_spec.NODE_INPUT, C_NODE_INPUT),
        ("app.SENSOR_FRAMES", app_spec.SENSOR_FRAMES, C_SENSOR_FRAMES),
        ("app.CAN_RX_MESSAGES", app_spec.CAN_RX_MESSAGES, C_CAN_RX_MESSAGES),
        ("app.REACTIONS", app_spec.REACTIONS, _C_REACTIONS),
        ("app.UART_INPUTS", app_spec.UART_INPUTS, _C_UART_INPUTS),
        ("app.CAN_LINK_CHECK", app_spec.CAN_LINK_CHECK, _C_CAN_LINK_CHECK),
        ("app.UART_LINK_CHECK", app_spec.UART_LINK_CHECK, _C_UART_LINK_CHECK),
        ("health.SENSOR_INPUTS", health_spec.SENSOR_INPUTS, C_INPUTS[1:]),
        ("health.VELOCITY", health_spec.VELOCITY, C_AGED_INPUTS[-1]),
        (
            "the Jetson -> STM32 messages",
            tuple(r.msg_name() for r in LINK_MESSAGES[Direction.JETSON_TO_STM32]),
            (
                "HEARTBEAT",
                "SET_POSITION_TARGET_LOCAL_NED",
                "VISION_POSITION_ESTIMATE",
                "COMMAND_LONG",
            ),
        ),
        (
            "AppConfig's fields",
            frozenset(f.name for f in dataclasses.fields(AppConfig)),
            C_APP_CONFIG_FIELDS,
        ),
        (
            "HealthParams' fields",
            tuple(f.name for f in dataclasses.fields(HealthParams)),
            tuple(f[0] for f in HealthParamsC._fields_),
        ),
    ]
    for what, got, implemented in checks:
        if got != implemented:
            raise _changed(what, got, implemented)
    db = load_database()
    for name, signals in _C_DBC_SIGNALS.items():
        got_signals = db.message(name).signal_names
        if got_signals != signals:
            raise _changed(f"the DBC's {name} signals", got_signals, signals)


_C_REACTIONS = {
    "nan": "refuse", "range": "refuse", "rate": "refuse", "innovation": "refuse",
    "future": "refuse", "stuck": "lose", "cross_check": "lose", "lost": "lose",
    "stale": "record", "heartbeat": "node", "overrun": "record", "watchdog": "reset",
    "reset": "record", "cleared": "record", "auth": "record", "replay": "record",
    "counter": "record", "filter": "record",
}  # fmt: skip
_C_UART_INPUTS = {"VISION_POSITION_ESTIMATE": "fix", "SET_POSITION_TARGET_LOCAL_NED": "reference"}
_C_CAN_LINK_CHECK = {
    "counter_conflict": "counter", "replayed": "counter", "filtered": "filter",
    "unknown_id": "filter",
}  # fmt: skip
_C_UART_LINK_CHECK = {
    "bad_signature": "auth", "unsigned": "auth", "overlap": "auth", "replayed": "replay",
    "future": "future",
}  # fmt: skip
# the raw values the C app packs in these frames, in this order
_C_DBC_SIGNALS = {
    "STM32_HB": ("State", "FaultFlags", "RxErrors"),
    "TAU_ACHIEVED": ("TauU", "TauW", "TauR"),
    "PWM_AUTH": ("Freshness", "Mac"),
}


def _fill_limits(target: ctypes.Structure, record: Any) -> None:
    """Copy a (nested) dataclass of ints into the C struct of the same field names."""
    for field in target._fields_:
        name = field[0]
        value = getattr(record, name)
        sub = getattr(target, name)
        if isinstance(sub, ctypes.Structure):
            _fill_limits(sub, value)
        else:
            setattr(target, name, int(value))


def _bits(names: Sequence[str], chosen: frozenset[str]) -> int:
    return sum(1 << i for i, n in enumerate(names) if n in chosen)


def app_config_c(cfg: AppConfig, law: TickFirmware) -> AppConfigC:
    """The C configuration of the app ``cfg`` running laws like ``law`` (a fixed-point law:
    its integer constants, and the allocation's and the PWM map's with the full chain)."""
    check_spec()
    if not isinstance(law, FixedControlLaw):
        raise ParameterError(
            "control_factory", type(law).__name__, "a factory of fixed-point or C laws"
        )
    out = AppConfigC()
    for i in range(N_INPUTS):
        out.stale_us[i] = cfg.stale_us[i]
        out.failsafe_us[i] = cfg.failsafe_us[i]
    out.velocity_stale_us = cfg.velocity_stale_us
    out.velocity_failsafe_us = cfg.velocity_failsafe_us
    out.velocity_required = cfg.velocity_required
    out.boot_grace_us = cfg.boot_grace_us
    rows = [
        e for e in budget.schedule(cfg.telemetry_profile) if e.direction.value == "stm32_to_jetson"
    ]
    if len(rows) > MAX_TELEMETRY:
        raise CFirmwareError(f"{len(rows)} telemetry rows: the C app holds {MAX_TELEMETRY}")
    out.n_telemetry = len(rows)
    for i, e in enumerate(rows):
        if e.key not in TELEMETRY_KEYS:
            raise _changed("a telemetry key", e.key, tuple(TELEMETRY_KEYS))
        out.telemetry[i] = TmRowC(TELEMETRY_KEYS[e.key], int(e.event), e.period_ticks, e.phase_tick)
    signing = cfg.signing
    out.signing = signing is not None
    if signing is not None:
        for i, b in enumerate(signing.key):
            out.signing_key[i] = b
        out.signing_link_id = signing.link_id
        out.rx_require_signed = _bits(C_RX_MESSAGES, DEFAULT_SIGNED[Direction.JETSON_TO_STM32])
        out.tx_signed = _bits(C_TX_MESSAGES, DEFAULT_SIGNED[Direction.STM32_TO_JETSON])
    out.future_window = STM32_FUTURE_WINDOW
    for name, _ in MavLimitsC._fields_:
        setattr(out.limits, name, float(getattr(DEFAULT_LIMITS, name)))
    out.send_tau_frame = cfg.send_tau_frame
    _fill_limits(out.health, cfg.health)
    out.session_start = cfg.session_start
    for i, b in enumerate(cfg.pwm_key):
        out.pwm_key[i] = b
    out.yaw_lsb_rad = app_spec.YAW_LSB_RAD
    out.yaw_rate_lsb_rad_s = app_spec.YAW_RATE_LSB_RAD_S
    out.depth_lsb_m = app_spec.DEPTH_LSB_M
    out.velocity_lsb_m_s = app_spec.VELOCITY_LSB_M_S
    out.mm_per_m = float(app_spec.MM_PER_M)
    out.tau_force_lsb_n = app_spec.TAU_FORCE_LSB_N
    out.tau_heave_lsb_n = app_spec.TAU_HEAVE_LSB_N
    out.tau_moment_lsb_nm = app_spec.TAU_MOMENT_LSB_NM
    out.nv_write_period_us = app_spec.NV_WRITE_PERIOD_US
    out.heartbeat_period_ticks = app_spec.HEARTBEAT_PERIOD_TICKS
    _can_config(out)
    for i, p in enumerate(app_spec.FAILSAFE_PULSES):
        out.failsafe_pulses[i] = p
    out.full_chain = isinstance(law, FixedControlChain)
    out.chain.law = law_params_c(law.params_q)
    if isinstance(law, FixedControlChain):
        out.chain.alloc = alloc_params_c(law.alloc_q)
        out.chain.pwm = pwm_params_c(law.pwm_params)
    return out


def _can_config(out: AppConfigC) -> None:
    db = load_database()
    out.n_can_rx = len(C_CAN_RX_MESSAGES)
    for i, name in enumerate(C_CAN_RX_MESSAGES):
        layout = db.message(name)
        e = out.can_rx[i]
        e.frame_id = layout.frame_id
        e.subject = SUBJECT_INDEX[app_spec.CAN_SUBJECT.get(name, "stm32")]
        if name in C_SENSOR_FRAMES:
            inp, signals = C_SENSOR_FRAMES[name]
            e.role = ROLES[inp]
            e.n_values = len(signals)
            for k, signal in enumerate(signals):
                e.value_index[k] = layout.signal_names.index(signal)
                top = 1 << (layout.signal(signal).length - 1)  # no reading: the extremes
                e.markers[k][0], e.markers[k][1] = top - 1, -top
        else:
            e.role = ROLE_HEARTBEAT
            e.node = C_NODES.index(C_NODE_HEARTBEATS[name])
            e.value_index[0] = layout.signal_names.index("State")
            e.flags_index = layout.signal_names.index("FaultFlags")
    pwm = db.pwm_messages
    if len(pwm) != CAN_PWM_FRAMES:
        raise _changed("the DBC's PWM frames", len(pwm), CAN_PWM_FRAMES)
    for f, (layout, chans) in enumerate(pwm):
        out.pwm_frame_ids[f] = layout.frame_id
        out.pwm_n_channels[f] = len(chans)
        for c, ch in enumerate(chans):
            out.pwm_channels[f][c] = ch
    out.tau_frame_id = db.message("TAU_ACHIEVED").frame_id
    auth = db.message(AUTH_FRAME)
    out.auth_frame_id = auth.frame_id
    out.auth_data_id = auth.secoc_data_id
    out.hb_frame_id = db.message("STM32_HB").frame_id
    ids = [m.frame_id for m in db.authenticated_by(AUTH_FRAME)]
    out.n_authenticated = len(ids)
    for i, fid in enumerate(ids):
        out.authenticated_ids[i] = fid


# --------------------------------------------------------------------------------------
# The app
# --------------------------------------------------------------------------------------


class _HeldError:
    """The first exception a port raised inside a C call, raised again after it."""

    def __init__(self) -> None:
        self.exc: BaseException | None = None

    def guard(self, fn: Callable[..., Any], default: Any) -> Callable[..., Any]:
        def call(*args: Any) -> Any:
            try:
                return fn(*args)
            except BaseException as exc:
                if self.exc is None:
                    self.exc = exc
                return default

        return call

    def raise_held(self) -> None:
        exc, self.exc = self.exc, None
        if exc is not None:
            raise exc


class _CSigningClock:
    """The part of the app's SigningClock a mode uses: start_rtc."""

    def __init__(self, owner: CFirmwareApp) -> None:
        self._owner = owner

    def start_rtc(self, rtc_at_zero: int, boot_us: int = 0) -> None:
        """What the RTC reads at t = 0, learnt after boot (SigningClock.start_rtc)."""
        self._owner.lib.tasr_host_app_start_rtc(self._owner._app, rtc_at_zero, boot_us)


class _CMavlinkReceiver:
    """The C receiver's counters and listeners, as MavlinkReceiver presents them."""

    def __init__(self, owner: CFirmwareApp) -> None:
        self._owner = owner
        self.listeners: list[Callable[[Received], None]] = []
        self._decoder = mavlink2.MAVLink(None)
        self._records: dict[int, type[MavMessage]] = {
            int(r.MAV_CLASS.id): r for r in LINK_MESSAGES[Direction.JETSON_TO_STM32]
        }
        self._keyed = owner.config.signing is not None

    def add_listener(self, listener: Callable[[Received], None]) -> None:
        """Call ``listener(received)`` with every accepted frame, in order."""
        self.listeners.append(listener)

    @property
    def counters(self) -> MavlinkRxCounters:
        """A snapshot of the counters."""
        c = (u32 * N_MAV_COUNTERS)()
        self._owner.lib.tasr_host_app_mav_counters(self._owner._app, c)
        return MavlinkRxCounters(*c)

    def received(self, frame: bytes) -> Received:
        """The Received record of an accepted frame (decoded again here, for listeners)."""
        msg = self._decoder.decode(bytearray(frame))
        record = self._records[frame[7] | frame[8] << 8 | frame[9] << 16].from_mavlink(msg)
        signed = bool(frame[2] & 1)
        verified = signed and self._keyed
        return Received(
            record, frame[5], frame[6], frame[4], verified,
            frame[-13] if verified else None,
            int.from_bytes(frame[-12:-6], "little") if verified else None, frame,
        )  # fmt: skip


class _CCanReceiver:
    """The C receiver's counters and listeners, as CanReceiver presents them."""

    def __init__(self, owner: CFirmwareApp) -> None:
        self._owner = owner
        self.listeners: list[Callable[[DecodedCanFrame], None]] = []
        self._layouts = [load_database().message(n) for n in C_CAN_RX_MESSAGES]

    def add_listener(self, listener: Callable[[DecodedCanFrame], None]) -> None:
        """Call ``listener(decoded)`` with every accepted frame, in order."""
        self.listeners.append(listener)

    def _counters(self, index: int) -> CanRxCounters:
        c = (u32 * N_CAN_COUNTERS)()
        self._owner.lib.tasr_host_app_can_counters(self._owner._app, index, c)
        return CanRxCounters(*c)

    def counters(self, name: str) -> CanRxCounters:
        """A snapshot of the counters of message ``name``."""
        return self._counters(C_CAN_RX_MESSAGES.index(name))

    def totals(self) -> CanRxCounters:
        """Counters summed over every accepted id (unknown_id / filtered are separate)."""
        per_id = [self._counters(i) for i in range(len(C_CAN_RX_MESSAGES))]
        return CanRxCounters(
            *(sum(getattr(c, n) for c in per_id) for n in CAN_COUNTER_NAMES)
        )  # fmt: skip

    def _other(self) -> tuple[int, int]:
        c = (u32 * 2)()
        self._owner.lib.tasr_host_app_can_other(self._owner._app, c)
        return c[0], c[1]

    @property
    def unknown_id(self) -> int:
        """Frames of ids not in the DBC."""
        return self._other()[0]

    @property
    def filtered(self) -> int:
        """Frames of DBC messages this node does not accept."""
        return self._other()[1]

    def decoded(self, index: int, frame: CanFrameC, counter: int, lost: int) -> DecodedCanFrame:
        """The DecodedCanFrame of an accepted frame (for listeners)."""
        layout = self._layouts[index]
        data = bytes(frame.data[: frame.dlc])
        raw = dict(zip(layout.signal_names, layout.unpack(data), strict=True))
        return DecodedCanFrame(
            frame.timestamp_us, layout.name, layout.frame_id, counter, raw, lost
        )  # fmt: skip


class CFirmwareApp:
    """The STM32 application in C, with the interface of
    :class:`~firmware_py.stm32.app.FirmwareApp`.

    ``control_factory`` makes the C laws (:class:`~firmware_py.stm32.c_law.CControlLaw`,
    or :class:`~firmware_py.stm32.c_law.CControlChain` with the full actuators): it is
    called once here, for the law's constants, and again each time the C app starts a
    law, for that law's mirror (see the module docstring).
    """

    def __init__(
        self,
        hal: Hal,
        control_factory: Callable[[], TickFirmware],
        config: AppConfig | None = None,
    ) -> None:
        self.clock, self.uart, self.can, self.pwm, self.nv = (
            hal.clock, hal.uart, hal.can, hal.pwm, hal.nv,
        )  # fmt: skip
        self.control_factory = control_factory
        self.config = config if config is not None else AppConfig()
        self.limits = self.config.health
        self.lib = load_app_library()
        probe = control_factory()
        if not isinstance(probe, CControlLaw | CControlChain):  # the mirrors follow C state
            raise ParameterError(
                "control_factory", type(probe).__name__, "a factory of C laws (firmware = c)"
            )
        self._cfg = app_config_c(self.config, probe)
        self._held = _HeldError()
        self._read_rest = b""
        self._hal = self._hal_c()
        self._app = ctypes.create_string_buffer(self.lib.tasr_sizeof_app())
        self.rx = _CMavlinkReceiver(self)
        self.can_rx = _CCanReceiver(self)
        self.signing_clock = _CSigningClock(self)
        rc = self.lib.tasr_host_app_init(
            self._app, ctypes.byref(self._cfg), ctypes.byref(self._hal)
        )
        self._held.raise_held()
        if rc != 0:
            raise CFirmwareError("the C app refused its CAN configuration (an id not in the DBC)")
        self._listen()
        self.detections: list[Detection] = []
        self._outside: list[Detection] = []  # made between ticks: the next report has them
        self.control: TickFirmware | None = None  # the running law's mirror
        self.last_result: TickResult | None = None

    # --- the HAL behind C function pointers ------------------------------------------------

    def _hal_c(self) -> HalC:
        g = self._held.guard
        clock, uart, can, pwm, nv = self.clock, self.uart, self.can, self.pwm, self.nv

        def micros(_: int | None) -> int:
            return clock.micros()

        def uart_write(_: int | None, data: Any, n: int) -> int:
            return uart.write(ctypes.string_at(data, n))

        def uart_read(_: int | None, buf: Any, cap: int) -> int:
            data = self._read_rest or uart.read()
            data, self._read_rest = data[:cap], data[cap:]
            ctypes.memmove(buf, data, len(data))
            return len(data)

        def can_send(_: int | None, fid: int, data: Any, dlc: int) -> int:
            return int(can.send(fid, ctypes.string_at(data, dlc)))

        def can_recv(_: int | None, out: Any) -> int:
            frame = can.recv()
            if frame is None:
                return 0
            f = out.contents
            f.timestamp_us, f.arbitration_id, f.dlc = (
                frame.timestamp_us,
                frame.arbitration_id,
                len(frame.data),
            )
            ctypes.memmove(f.data, frame.data, len(frame.data))
            return 1

        def can_filters(_: int | None, ids: Any, masks: Any, n: int) -> None:
            can.set_filters(tuple((ids[i], masks[i]) for i in range(n)))

        def pwm_write(_: int | None, ch: int, pulse: int) -> None:
            pwm.write(ch, pulse)

        def pwm_push(_: int | None) -> None:
            pwm.push()

        def nv_read(_: int | None, key: bytes, buf: Any, cap: int) -> int:
            assert nv is not None
            rec = nv.read(key.decode())
            if rec is None:
                return -1
            ctypes.memmove(buf, rec, min(len(rec), cap))
            return len(rec)

        def nv_write(_: int | None, key: bytes, data: Any, n: int) -> None:
            assert nv is not None
            nv.write(key.decode(), ctypes.string_at(data, n))

        hal = HalC(
            None, MICROS_FN(g(micros, 0)), UART_WRITE_FN(g(uart_write, 0)),
            UART_READ_FN(g(uart_read, 0)), CAN_SEND_FN(g(can_send, 1)),
            CAN_RECV_FN(g(can_recv, 0)), CAN_FILTERS_FN(g(can_filters, None)),
            PWM_WRITE_FN(g(pwm_write, None)), PWM_PUSH_FN(g(pwm_push, None)),
        )  # fmt: skip
        if nv is not None:
            hal.nv_read = NV_READ_FN(g(nv_read, -1))
            hal.nv_write = NV_WRITE_FN(g(nv_write, None))
        return hal

    def _listen(self) -> None:
        g = self._held.guard

        def on_mavlink(_: int | None, frame: Any, n: int) -> None:
            if self.rx.listeners:
                got = self.rx.received(ctypes.string_at(frame, n))
                for listener in self.rx.listeners:
                    listener(got)

        def on_can(_: int | None, index: int, frame: Any, counter: int, lost: int) -> None:
            if self.can_rx.listeners:
                d = self.can_rx.decoded(index, frame.contents, counter, lost)
                for listener in self.can_rx.listeners:
                    listener(d)

        self._on_mavlink = MAV_FRAME_FN(g(on_mavlink, None))  # kept alive with the app
        self._on_can = CAN_FRAME_FN(g(on_can, None))
        self.lib.tasr_host_app_listen(self._app, self._on_mavlink, self._on_can, None)

    # --- the firmware ---------------------------------------------------------------------

    @property
    def state(self) -> State:
        """The firmware state."""
        return State(self.lib.tasr_host_app_state(self._app))

    @property
    def counters(self) -> AppCounters:
        """The sticky counters (a snapshot, as app.AppCounters)."""
        c = AppCountersC()
        self.lib.tasr_host_app_counters(self._app, ctypes.byref(c))
        counts, order = (u32 * N_MAV_TX)(), (i32 * N_MAV_TX)()
        n = self.lib.tasr_host_app_tx_saturated(self._app, counts, order)
        saturated = {C_TX_MESSAGES[order[i]]: counts[order[i]] for i in range(n)}
        return AppCounters(
            ticks=c.ticks,
            stale=dict(zip(C_AGED_INPUTS, c.stale, strict=True)),
            failsafe_entries=c.failsafe_entries,
            degraded_entries=c.degraded_entries,
            arm_refused=c.arm_refused,
            commands=c.commands,
            saturated_ticks=c.saturated_ticks,
            uart_tx_dropped=c.uart_tx_dropped,
            can_tx_dropped=c.can_tx_dropped,
            refused=dict(zip(C_AGED_INPUTS, c.refused, strict=True)),
            overruns=c.overruns,
            watchdog_resets=c.watchdog_resets,
            detections=c.detections,
            telemetry_saturated=saturated,
        )

    def detect(self, check: str, subject: str) -> Detection | None:
        """Report that ``check`` fired for ``subject`` now (FirmwareApp.detect)."""
        if check not in health_spec.CHECKS:
            raise ParameterError("check", check, f"one of {health_spec.CHECKS}")
        if subject not in health_spec.SUBJECTS:
            raise ParameterError("subject", subject, f"one of {health_spec.SUBJECTS}")
        got = self.lib.tasr_host_app_detect(
            self._app, ctypes.byref(self._hal), health_spec.CHECKS.index(check),
            SUBJECT_INDEX[subject],
        )  # fmt: skip
        self._held.raise_held()
        if not got:
            return None
        c = DetectionC()
        self.lib.tasr_host_app_last_detection(self._app, ctypes.byref(c))
        d = _detection(c)
        self.detections.append(d)
        self._outside.append(d)
        return d

    def store_signing_time(self) -> None:
        """Write the signing time to the persistent storage (no storage: nothing)."""
        self.lib.tasr_host_app_store_signing_time(self._app, ctypes.byref(self._hal))
        self._held.raise_held()

    def shutdown(self) -> None:
        """An orderly stop (power-down): the signing time is stored."""
        self.store_signing_time()

    def tick(self) -> TickReport:
        """One 20 ms control tick, in C."""
        self.lib.tasr_host_app_tick(self._app, ctypes.byref(self._hal))
        self._held.raise_held()
        rep = self.lib.tasr_host_app_report(self._app).contents
        if rep.law_started:
            self.control = self.control_factory()  # the new law's mirror
        result = self._mirror(rep) if rep.has_result else None
        if not self.lib.tasr_host_app_law_running(self._app):
            self.control = None
        self.last_result = result
        # this tick's detections: those made since the last tick first (recorded then)
        made = len(self._outside)
        detections = [_detection(rep.detections[i]) for i in range(rep.n_detections)]
        detections[:made] = self._outside
        self.detections += detections[made:]
        self._outside = []
        ages = tuple(rep.age_us[i] if rep.has_age[i] else None for i in range(N_INPUTS))
        meas = None
        if rep.has_measurement:
            m = rep.meas
            g = rep.gaps
            meas = Measurement(
                rep.t_us, m[0], m[1], m[2], m[3], m[4], m[5], m[6], (g[0], g[1], g[2])
            )
        ref = None
        if rep.has_reference:
            r = rep.reference
            ref = Reference(r.t_us, *(getattr(r, n) for n in _REF_FIELDS))
        return TickReport(
            rep.t_us, State(rep.state), ages, meas, ref, result,  # type: ignore[arg-type]
            tuple(rep.pulses), rep.uart_rx_bytes, rep.can_rx_frames, tuple(detections),
        )  # fmt: skip

    def _mirror(self, rep: AppReportC) -> TickResult:
        """The running law's mirror follows the C law's tick; the tick's result."""
        law = self.control
        if not isinstance(law, CControlLaw | CControlChain):
            raise CFirmwareError("the C app ran a law without a mirror (no law was started)")
        cs = self.lib.tasr_host_app_law(self._app).contents
        started = law.state.started
        law.state = state_from_c(cs.law)
        out = out_from_c(rep.out, law.state.sat)
        applied = (rep.applied[0], rep.applied[1], rep.applied[2])
        pulses: tuple[int, ...] | None = None
        if isinstance(law, CControlChain):
            prev = BranchState(bool(rep.branch_before.upper), rep.branch_before.held_ticks)
            law.branch = BranchState(bool(rep.branch_after.upper), rep.branch_after.held_ticks)
            law.counters = list(rep.chain_counters)
            law.allocation_saturated_ticks = rep.allocation_reduced_ticks
            law._account(out, applied, prev)
            pulses = tuple(rep.pulses)
        res = _result(law, out, started, applied, pulses)
        return TickResult(res.control, wrench_from_q(*applied), pulses)


def _detection(c: DetectionC) -> Detection:
    return Detection(
        c.t_us, health_spec.CHECKS[c.check], health_spec.SUBJECTS[c.subject], State(c.state)
    )


__all__ = ["CFirmwareApp", "CFirmwareError", "app_config_c", "check_spec", "load_app_library"]
