"""The interface control document, generated from the code and the DBC (``tasr-fil icd``).

``render_icd()`` returns ``docs/icd.md`` as text: every message on every link with
direction, rate and real worst-case frame size, the DBC's frames and signals, and the
per-tick budget tables. The file is never edited by hand; a test asserts it equals the
rendering. Nothing here touches files: the command-line front end (``--out`` writes the
file, ``--check`` compares it) is ``hil_bridge.commands.icd``.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from protocols import budget as bd
from protocols.can_codec import (
    COUNTER_MOD,
    CRC8_INIT,
    CRC8_POLY,
    CRC8_XOR_OUT,
    DBC_NAME,
    acceptance_filters,
    load_database,
    receiving_messages,
)
from protocols.mavlink_codec import (
    DEFAULT_INITIAL_TIMESTAMP,
    DEFAULT_SIGNED,
    JETSON_COMPONENT_ID,
    JETSON_FUTURE_WINDOW,
    JETSON_SYSTEM_ID,
    LINK_MESSAGES,
    NEW_STREAM_WINDOW,
    STM32_COMPONENT_ID,
    STM32_FUTURE_WINDOW,
    STM32_SYSTEM_ID,
    Direction,
    MavlinkRxCounters,
)
from protocols.mavlink_messages import DEFAULT_LIMITS
from protocols.secoc import AUTH_FRAME, CANDIDATES, FRESHNESS_BITS, FV_WINDOW, MAC_BITS
from protocols.signing_time import STORED_LEN
from protocols.timing import TICK_US, can_frame_bits

UART_BAUDS = (57_600, 115_200, 921_600)  # [bit/s] budget tables
CAN_BITRATES = (125_000, 500_000, 1_000_000)  # [bit/s]

_DIR_LABEL = {
    Direction.JETSON_TO_STM32: "Jetson → STM32",
    Direction.STM32_TO_JETSON: "STM32 → Jetson",
}

_CARRIES = {
    bd.HEARTBEAT: "presence; STM32: armed flag (base_mode), custom mode, MAV_STATE",
    bd.SET_POSITION_TARGET: (
        "reference sample: x, y, z, ẋ, ẏ, ż, ẍ, ÿ, z̈, θ_ref, r_ref (type_mask 0)"
    ),
    bd.POSITION_FIX: "global position fix x, y, z with its timestamp (usec)",
    bd.COMMAND_LONG: "MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE",
    bd.COMMAND_ACK: "result of a COMMAND_LONG (MAV_RESULT)",
    bd.ATTITUDE: "yaw (IMU, wrapped) and yaw-rate estimate; roll = pitch = 0",
    bd.LOCAL_POSITION: "position and velocity estimates (LESO z1, z2 rotated to the world)",
    bd.SERVO_PORT0: "PWM channels 0-15 [µs] (servo1..16_raw)",
    bd.SERVO_PORT1: "PWM channels 16-17 [µs] (servo1_raw, servo2_raw)",
    bd.SYS_STATUS: "health bitmaps, load, fault counters",
    bd.LESO_DEBUG: "LESO disturbance estimates z3_u, z3_r, z3_w",
}

_COUNTER_TEXT = {
    "frames_ok": "frames delivered",
    "bytes_skipped": "bytes discarded while hunting for a frame start (garbage, MAVLink 1)",
    "crc_error": "CRC-16/MCRF4XX with the message's CRC_EXTRA does not match",
    "unknown_id": "message id not expected on this direction",
    "bad_length": "payload length 0 or longer than the message",
    "bad_flags": "incompat flags other than SIGNED (0x01)",
    "unsigned": "unsigned frame of a message that must be signed",
    "bad_signature": "signature does not verify with the key",
    "replayed": "signed before this boot (an earlier session or a reset), not newer than "
    "its stream's last, or a new stream > 60 s old",
    "future": "signed further ahead of the receiver's clock than its future window",
    "overlap": "an authentic frame started inside the frame accepted before it (counted, both "
    "delivered)",
    "non_finite": "NaN or ±Inf in a checked float field",
    "out_of_range": "checked field outside its limits, enum or type_mask/frame rules",
    "wrong_target": "addressed to another system/component",
    "seq_lost": "sequence numbers never received as an authentic frame (lost or dropped)",
}


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _g(x: float) -> str:
    return f"{x:g}"


def _exact(x: float) -> str:
    """Shortest text that reads back as the same float (scales like 2⁻¹² stay exact)."""
    return str(int(x)) if float(x).is_integer() else repr(float(x))


def _mavlink_section() -> list[str]:
    L: list[str] = []
    default = {(e.direction, e.key): e for e in bd.schedule(bd.DEFAULT_PROFILE)}
    full = {(e.direction, e.key): e for e in bd.schedule(bd.FULL_PROFILE)}
    rows = []
    for (d, key), e in default.items():
        signed = key in bd.signed_keys(d)
        name = key.split(" ")[0]
        msg_id = getattr(mavlink2, f"MAVLINK_MSG_ID_{name}")
        ev = " (event, max)" if e.event else ""
        rows.append(
            [
                key,
                str(msg_id),
                _DIR_LABEL[d],
                f"{e.rate_hz} Hz{ev}, tick {e.phase_tick}"
                if not e.event
                else f"{e.rate_hz} Hz{ev}",
                f"{full[(d, key)].rate_hz} Hz",
                "yes" if signed else "no",
                str(bd.frame_size(key, d, signed)),
                _CARRIES[key],
            ]
        )
    L += _table(
        [
            "Message",
            "Id",
            "Direction",
            "Default rate",
            "Full rate",
            "Signed",
            "Size [B]",
            "Carries",
        ],
        rows,
    )
    L += [
        "",
        "Size is `len(frame)` of a frame with the largest content the project sends (MAVLink 2",
        "trims trailing zero bytes of the payload, so real frames may be shorter), including",
        "the 13-byte signature where signed. Phase = the tick (mod 50/f) a periodic message is",
        "sent in. Event messages are sent on demand; the rate is the most the budget allows for.",
        "",
        "No custom message is used: every need is met by the `common` dialect, so any MAVLink",
        "tool (pymavlink, QGroundControl, MAVProxy) decodes the link unmodified.",
        "",
        "**Position fix: VISION_POSITION_ESTIMATE, not ATT_POS_MOCAP.** The locating system",
        "measures position only; ATT_POS_MOCAP requires an attitude quaternion (16 B more a",
        "frame, and a meaningless one), VISION_POSITION_ESTIMATE carries x, y, z with a µs",
        "timestamp (`usec`) and its unused angles cost nothing when 0 (trailing-zero",
        "trimming). The extension fields (covariance, reset_counter) are not sent:",
        "reset_counter sits after the 84-byte covariance and would add 85 B a frame.",
        "",
        "### Endpoints and addressing",
        "",
        f"- STM32: system {STM32_SYSTEM_ID}, component {STM32_COMPONENT_ID}"
        " (MAV_COMP_ID_AUTOPILOT1), HEARTBEAT type MAV_TYPE_SUBMARINE, autopilot"
        " MAV_AUTOPILOT_GENERIC.",
        f"- Jetson: system {JETSON_SYSTEM_ID}, component {JETSON_COMPONENT_ID} "
        "(MAV_COMP_ID_ONBOARD_COMPUTER), HEARTBEAT type MAV_TYPE_ONBOARD_CONTROLLER, autopilot"
        " MAV_AUTOPILOT_INVALID.",
        "- SET_POSITION_TARGET_LOCAL_NED and COMMAND_LONG target the STM32, COMMAND_ACK the",
        "  commanding Jetson; the receiver drops other targets (`wrong_target`), target",
        "  component 0 (all) is accepted.",
        "- Messages accepted per direction: "
        + "; ".join(
            f"{_DIR_LABEL[d]}: " + ", ".join(r.msg_name() for r in LINK_MESSAGES[d])
            for d in (Direction.JETSON_TO_STM32, Direction.STM32_TO_JETSON)
        )
        + ". Any other id is `unknown_id`.",
        "",
        "### Field use",
        "",
        "- **SET_POSITION_TARGET_LOCAL_NED**: `time_boot_ms` = ⌊t_us / 1000⌋ mod 2³² of the",
        "  sample; x, y, z, vx, vy, vz, afx, afy, afz in NED; `yaw` = −θ_ref kept continuous",
        "  (unwrapped, the firmware needs no unwrapping), `yaw_rate` = −r_ref; `type_mask` = 0",
        "  (nothing ignored: a set bit means IGNORE, and the receiver refuses any other mask);",
        "  `coordinate_frame` = MAV_FRAME_LOCAL_NED. u_ref, w_ref and their derivatives are",
        "  computed by the firmware from these fields.",
        "- **VISION_POSITION_ESTIMATE**: `usec` = time the fix was taken [µs, exact]; x, y, z",
        "  NED; roll = pitch = yaw = 0 (yaw comes from the IMU on CAN).",
        "- **COMMAND_LONG**: arm/disarm = MAV_CMD_COMPONENT_ARM_DISARM (400), param1 1 arm /",
        "  0 disarm, param2 21196 forces; mode = MAV_CMD_DO_SET_MODE (176), param1 =",
        "  MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1), param2 = the firmware's custom mode number",
        "  (integral, < 2²⁴ so it is exact in float32). Other commands are delivered so the",
        "  firmware answers MAV_RESULT_UNSUPPORTED. `confirmation` counts retries.",
        "- **COMMAND_ACK**: command, result (MAV_RESULT), target = the commanding Jetson.",
        "- **HEARTBEAT** (STM32): base_mode bit MAV_MODE_FLAG_SAFETY_ARMED (128) = armed,",
        "  MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1); custom_mode = the firmware's mode number;",
        "  system_status = MAV_STATE.",
        "- **ATTITUDE**: `yaw` = −wrap(θ) ∈ [−π, π), `yawspeed` = −r estimate; roll, pitch and",
        "  their rates 0 (neglected by the model).",
        "- **LOCAL_POSITION_NED**: x, y (position fix / estimate), z (heave LESO z1), vx, vy",
        "  (u estimate rotated by the yaw), vz (heave LESO z2), all NED.",
        "- **SERVO_OUTPUT_RAW**: the 18 PWM channels in two messages sent in the same tick:",
        "  port 0 carries channels 0-15 in servo1_raw..servo16_raw (servo9..16 are MAVLink 2",
        "  extension fields), port 1 carries channels 16-17 in servo1_raw, servo2_raw (the",
        "  others 0). Channel map (plant): 0-3 water-jet ESCs, 4-7 ankle servos γ1..γ4, 8-11",
        "  hips, 12-15 knees, 16-17 lower-shell servos. `time_usec` is uint32 µs (wraps every",
        f"  71.6 min). Pulse widths ≤ {DEFAULT_LIMITS.pulse_max_us} µs, 0 = no pulse.",
        "- **DEBUG_VECT** `LESO_Z3`: x = z3_u [m/s²], y = z3_r [rad/s²], z = z3_w [m/s²], in the",
        "  firmware's own channel senses (counter-clockwise yaw, heave up): per-channel",
        "  quantities, not a NED vector. time_usec = µs.",
        "",
        "**SYS_STATUS carries:**",
        "",
    ]
    L += _table(
        ["Field", "Carries"],
        [
            [
                "onboard_control_sensors_present",
                "3D_GYRO (IMU yaw), ABSOLUTE_PRESSURE (depth), "
                "VISION_POSITION (fix), MOTOR_OUTPUTS (actuator node), YAW_POSITION, "
                "Z_ALTITUDE_CONTROL, XY_POSITION_CONTROL (the tracking controller)",
            ],
            [
                "onboard_control_sensors_enabled",
                "the sensor bits always; the control bits while armed and tracking",
            ],
            [
                "onboard_control_sensors_health",
                "3D_GYRO: yaw frames fresh and valid; "
                "ABSOLUTE_PRESSURE: depth frames fresh and valid; VISION_POSITION: fixes fresh "
                "and valid; MOTOR_OUTPUTS: actuator heartbeat fresh, no fault; control bits: "
                "all three inputs healthy",
            ],
            ["load", "firmware compute time per tick / 20 ms [d% = ‰]"],
            ["drop_rate_comm", "UART frames dropped / received since boot [c%]"],
            ["errors_comm", "UART frames dropped by the MAVLink receiver (all kinds)"],
            ["errors_count1", "CAN frames dropped (DLC, CRC, stale counter, range)"],
            ["errors_count2", "stale inputs: freshness violations of reference, fix, yaw, depth"],
            ["errors_count3", "ticks with actuator/allocation saturation"],
            ["errors_count4", "failsafe entries"],
            [
                "voltage_battery, current_battery, battery_remaining",
                "not measured: UINT16_MAX, −1, −1",
            ],
        ],
    )
    L += [
        "",
        "Counters are cumulative since boot, uint16 on the wire, saturating at 65535.",
        "",
        "### Signing (MAVLink 2)",
        "",
        "- Signed by default: "
        + "; ".join(
            f"{_DIR_LABEL[d]}: " + ", ".join(sorted(DEFAULT_SIGNED[d]))
            for d in (Direction.JETSON_TO_STM32, Direction.STM32_TO_JETSON)
        )
        + ". These change the receiver's state: reference, fix, arming/mode, the Jetson's",
        "  liveness (the STM32 judges it by its HEARTBEAT), the Jetson's view of a command,",
        "  and the STM32's HEARTBEAT carries the time a Jetson with a reset clock catches up",
        "  with. Telemetry changes nothing and goes unsigned (13 B less each). A receiver with",
        "  a key verifies every signed frame it gets, required or not.",
        "- Key: 32 bytes, configurable (`link.signing_key`); the built-in key is a published",
        "  development key for deterministic runs and must be replaced on hardware.",
        "- Signature = first 6 bytes of SHA-256(key ‖ frame from the 0xFD magic through the",
        "  CRC ‖ link id ‖ 6-byte little-endian timestamp).",
        "",
        "**Signing time** (the rules of mavlink.io's *Message signing*, Timestamp handling):",
        "",
        "- The timestamp is real time: 10 µs units since 2015-01-01T00:00:00Z, 48 bits. Each",
        "  node's real-time clock reads the session's start at t = 0 (`clock.start`, an ISO",
        f"  date; default 2024-01-01 = {DEFAULT_INITIAL_TIMESTAMP}; the wall clock in real-time",
        "  mode) and runs with simulated time.",
        "- Each node keeps its newest timestamp in persistent storage (a record of "
        f"{STORED_LEN} B: 48-bit",
        "  timestamp and its CRC-16; written every 10 s, at shutdown, and by the Jetson at boot)",
        "  and boots from max(clock, stored + 1): resets and later runs never reuse a",
        "  timestamp (`--state DIR` / `clock.state_dir`: a run starts from the storage another",
        "  left, the next session of the same robot). A node whose clock is behind its storage",
        "  (a clock reset) runs on from the stored value.",
        "- Every outgoing signed frame gets max(previous + 1, clock); a verified incoming",
        "  timestamp greater than the node's own is adopted.",
        "- The receiver verifies the signature FIRST (pymavlink 2.4.50 stores the timestamp",
        "  before verifying, so one forged far-future frame locks the genuine sender out), then",
        "  refuses (`replayed`) a frame signed before its own boot (an earlier session, or",
        "  before a reset: such a frame can never change the firmware's state), then (`future`)",
        "  one signed more than the future window ahead of its clock: "
        f"{STM32_FUTURE_WINDOW // 100} ms at the STM32",
        "  (the nodes' clocks agree to well within it, and a frame accepted that far ahead",
        "  holds the genuine stream off for less than the reference's 200 ms failsafe limit),",
        f"  {JETSON_FUTURE_WINDOW // 100_000} s at the Jetson (after a reset of its clock it is "
        "up to the storage's age behind,",
        "  and must adopt the STM32's time), then per stream (link id, system, component) one",
        "  not newer than the stream's last; a new stream is accepted at most "
        f"{NEW_STREAM_WINDOW // 100_000} s behind",
        "  the newest verified timestamp. Only then is the stream's timestamp stored.",
        "",
        "### Receiver behaviour and counters",
        "",
        "The receiver is a streaming parser (`feed(bytes, t_us) -> frames`). It hunts for the",
        "0xFD magic, checks flags, id and length from the header, waits for the whole frame,",
        "checks the CRC, then signing, sequence, decoding (pymavlink's layout), target and",
        "field values. No frame hides another: a dropped frame is rescanned from its second",
        "byte (a verified one from its signature block, its bytes before it being its own),",
        "and after an accepted frame the receiver goes on at the first place inside it where a",
        "signed frame may start (for a verified frame, inside its signature block only: a",
        "frame cut short borrows the next frame's first bytes). So an unsigned header whose",
        "CRC an attacker solved over the genuine frame's first bytes cannot swallow that frame",
        "(on the Jetson → STM32 link it is refused as unsigned anyway). A corrupted length byte",
        "can hold back the frames behind it until the claimed length (≤ 280 B, 24 ms at",
        "115200) has arrived. Every dropped frame is counted under exactly one kind; failed",
        "candidates inside a region already counted are not counted again. MAVLink 1 frames",
        "are not part of the link (skipped bytes).",
        "",
    ]
    L += _table(
        ["Counter", "Meaning"],
        [[k, v] for k, v in _COUNTER_TEXT.items() if k in MavlinkRxCounters.__dataclass_fields__],
    )
    lim = DEFAULT_LIMITS
    L += [
        "",
        "Field limits checked on receive (and on encode): |position| ≤ "
        f"{_g(lim.position_m)} m, |velocity| ≤ {_g(lim.velocity_m_s)} m/s, |acceleration| ≤ "
        f"{_g(lim.accel_m_s2)} m/s², |reference yaw| ≤ {_g(lim.yaw_rad)} rad (continuous), "
        f"|yaw rate| ≤ {_g(lim.yaw_rate_rad_s)} rad/s, ATTITUDE angles within float32(π), "
        f"pulse widths ≤ {lim.pulse_max_us} µs, |DEBUG_VECT| ≤ {_g(lim.debug_abs_max)}; "
        "floats finite; enums known (MAV_STATE, MAV_RESULT); SYS_STATUS load ≤ 1000,",
        "drop_rate_comm ≤ 10000.",
        "",
    ]
    return L


def _can_section() -> list[str]:
    db = load_database()
    L: list[str] = [
        f"One DBC file, `protocols/{DBC_NAME}`, is the single source of truth (cantools",
        "`load_file(..., strict=True)`). Classic CAN 2.0A, 11-bit identifiers, 1 Mbit/s by",
        "default (configurable in the budget). All signals little-endian (Intel), raw integers",
        "(firmware frames are packed from raw values, never scaled by cantools).",
        "",
    ]
    rows = [
        [
            f"0x{m.frame_id:03X}",
            m.name,
            str(m.dlc),
            ", ".join(m.senders),
            ", ".join(m.receivers),
            f"{m.cycle_time_ms} ms",
            f"0x{m.data_id:04X}",
            m.comment,
        ]
        for m in db.messages
    ]
    L += _table(
        ["Id", "Message", "DLC", "Sender", "Receivers", "Cycle", "E2E data id", "Content"], rows
    )
    L += ["", "**Signals** (bit = little-endian start bit | length; physical = raw · scale):", ""]
    srows = []
    for m in db.messages:
        srows.append(
            [m.name, "E2E_CRC", "0\\|8", "uint", "1", "", "0..255", "0..255", "CRC-8, see below"]
        )
        srows.append(
            [m.name, "E2E_Counter", "8\\|4", "uint", "1", "", "0..15", "0..15", "rolling counter"]
        )
        for s in m.signals:
            srows.append(
                [
                    m.name,
                    s.name,
                    f"{s.start}\\|{s.length}",
                    ("int" if s.signed else "uint"),
                    _exact(s.scale),
                    s.unit,
                    f"{_exact(s.minimum)}..{_exact(s.maximum)}",
                    f"{s.raw_min}..{s.raw_max}",
                    s.comment,
                ]
            )
    L += _table(
        [
            "Message",
            "Signal",
            "Bit",
            "Type",
            "Scale",
            "Unit",
            "Physical range",
            "Raw range",
            "Note",
        ],
        srows,
    )
    L += [
        "",
        "- PWM: pulse width [µs] as a 12-bit raw integer, 4 channels a frame (PWM_CMD_4",
        "  carries the last 2); 0 = no pulse. The five frames are sent every tick.",
        "- IMU yaw: int16 at 1e-4 rad, wrapped to (−π, π] (raw ±31416); yaw rate int16 at",
        "  1e-4 rad/s (±3.2766 rad/s; 32767 and −32768, the invalid markers, are refused).",
        "  World sense: counter-clockwise, z up.",
        "  The yaw rate is the BSC baseline's r (it has no observer); the LESO laws ignore it.",
        "- Depth: int24 at 0.1 mm, positive down (depth = −z); the node converts pressure with",
        "  ρ = 1000 kg/m³, g = 9.81 m/s². Range −10 m (out of water) .. 300 m. Why 0.1 mm: a",
        "  0.2 mbar-class pressure sensor (MS5837-30BA) resolves 2 mm of water, the 0.016 mbar",
        "  MS5837-02BA 0.16 mm; at 1 mm the frame itself was the coarsest step of the chain and",
        "  made τw and the heave LESO chatter from tick to tick (τw's tick-to-tick std 0.15 N",
        "  on the spiral, 0.015 N at 0.1 mm). 24 bits keep the range with room to spare.",
        "- DVL velocities (DVL_VEL): surge u and heave w over ground (bottom track), body",
        "  frame, heave positive up, int16 at 1e-4 m/s (±3.2766 m/s, three times the top",
        "  speed); the robot has no sway, so none is sent. 0.1 mm/s lies well below a DVL's",
        "  single-ping noise (mm/s), and one LSB moves the BSC baseline's command by",
        "  (k6 − a1)/a3 · 1e-4 = 2.5e-4 N in surge, (k8 − c1)/c3 · 1e-4 = 1.5e-4 N in heave.",
        "  The BSC baseline's u and w (it has no observer); the LESO laws ignore them.",
        "- Heartbeats (100 ms): State 0 boot, 1 operational, 2 safe (outputs neutral,",
        "  failsafe), 3 fault; FaultFlags bit 0 input stale, bit 1 receive errors since the",
        "  last heartbeat, bit 2 output saturated, bit 3 sensor/actuator fault, bits 4-7 0;",
        "  RxErrors = frames the node dropped since boot, saturating at 65535.",
        "- Spare bits are sent as 0 and covered by the CRC.",
        "",
        "### E2E protection (AUTOSAR profile 1 style)",
        "",
        f"- Byte 0: CRC-8 SAE J1850 (poly 0x{CRC8_POLY:02X}, init 0x{CRC8_INIT:02X}, xor-out "
        f"0x{CRC8_XOR_OUT:02X}, not reflected) over the 16-bit E2E data id (low byte, then",
        "  high byte) followed by bytes 1..DLC−1. Data ids are the DBC attribute `E2EDataID`",
        "  (0x1000 | frame id), so a frame delivered on the wrong id fails its CRC.",
        f"- Bits 8..11: rolling counter, +1 per frame sent on the id, modulo {COUNTER_MOD}.",
        "- Receiver per id, in order: unknown id (not in the DBC) → `unknown_id`; known but not",
        "  in the node's acceptance list → ignored (`filtered`); DLC ≠ DBC → `wrong_dlc`; CRC",
        "  mismatch → `crc_error`; a raw value outside the DBC [min, max] → `out_of_range`",
        "  (cantools never checks ranges on decode). Then the counter, against the last",
        "  ACCEPTED frame of the id (a refused frame changes nothing, so it cannot get the",
        "  genuine frame after it dropped). A frame must be new, not merely different:",
        "  counter = last with the same bytes → `stale_counter` (a repeat), with other bytes",
        "  → `counter_conflict` (a second sender on the id: what an early-counter spoofer",
        "  causes); counter ahead by delta ≥ 1 → accepted if the sender can have sent delta",
        "  frames since, delta ≤ ⌊(Δt + cycle/2) / cycle⌋ + 1 (Δt since the last accepted frame,",
        "  the DBC cycle time: half a cycle of jitter, one frame of slack), with",
        "  `counter_jumps` += 1 and `lost_frames` += delta − 1 when delta > 1; otherwise an",
        "  old frame replayed → `replayed`. A replay 1 to 13 frames old is refused whenever",
        "  its sender is alive, 14 old within half a cycle of the genuine frame; 15 old carries",
        "  the next counter, which a 4-bit counter cannot tell from the next frame: the genuine",
        "  frame after it then shows as a conflict. The first frame after start, and any after",
        "  16 silent cycles, accepts any counter. Every frame dropped is counted once.",
        "- The STM32 reports `counter_conflict` and `replayed` as the check `counter` (subject",
        "  the input or node of the message), `filtered` and `unknown_id` — frames its hardware",
        "  filter should have kept out — as `filter`.",
        "",
        "### Receive path (STM32F4 bxCAN, as emulated)",
        "",
        "- 14 filter banks: a 16-bit bank holds four exact identifiers (list mode) or two",
        "  id/mask pairs (mask mode) and feeds one of two hardware FIFOs. Each node sets its",
        "  banks to its DBC receive list (the STM32: "
        + ", ".join(f"0x{fid:03X}" for fid, _ in acceptance_filters(receiving_messages("STM32")))
        + ", two",
        "  banks); a frame no filter accepts never enters a FIFO and costs the node nothing, at",
        "  any rate.",
        "- Each hardware FIFO holds 3 frames (FIFO-locked: the fourth is lost, `hw_overruns`).",
        "  The FIFO-pending interrupt moves each frame about 2 µs after its arrival into the",
        "  node's software receive queue (`link.can.rx_fifo_frames`, 16), which the firmware",
        "  drains once a tick; a frame finding it full is lost (`rx_overruns`). A FIFO so never",
        "  holds more than one frame (the shortest frame takes "
        f"{can_frame_bits(0)} µs at 1 Mbit/s); what the",
        "  filter passes in a tick must fit the queue, and the budget checks that (§5).",
        "",
        "### Authenticated actuator commands (AUTOSAR SecOC style)",
        "",
        "The E2E CRC and counter catch errors, not senders: any node can send a PWM_CMD frame",
        f"with a valid CRC. So each tick the STM32 follows its commands with `{AUTH_FRAME}`"
        f" (0x{db.message(AUTH_FRAME).frame_id:03X}, last in",
        "arbitration among them), which authenticates the frames whose DBC attribute",
        "`SecOCAuthenticator` names it: "
        + ", ".join(m.name for m in db.authenticated_by(AUTH_FRAME))
        + " (the last in the",
        "ideal-actuator rehearsal only).",
        "",
        f"- `Freshness` ({FRESHNESS_BITS} bits): the low bits of the freshness value FV, the "
        "STM32's",
        "  signing time (10 µs since 2015-01-01, persisted, so never reused across resets and",
        f"  sessions; {FRESHNESS_BITS} bits = {(1 << FRESHNESS_BITS) // 100_000:.0f} s of range).",
        f"- `Mac` ({MAC_BITS} bits): the first {MAC_BITS // 8} bytes (little-endian) of "
        "HMAC-SHA256(key,",
        f"  SecOCDataID 0x{db.message(AUTH_FRAME).secoc_data_id:04X} (2 B) ‖ FV (6 B) ‖ for each "
        "authenticated frame of the tick in",
        "  id order: its id (2 B) and its payload), all little-endian. Key: SecOCKeyId "
        f"{db.message(AUTH_FRAME).secoc_key_id}, 32 bytes;",
        '  the built-in one is a published development key (SHA-256 of "tasr-fil development',
        '  CAN key") and must be replaced on hardware.',
        "- The actuator node holds every command frame whose DLC, CRC and ranges are right",
        f"  (the newest {CANDIDATES} of each id: the MAC decides, so a spoofer that takes the next",
        "  counter cannot get the genuine frame refused) and applies the tick's set only when",
        f"  `{AUTH_FRAME}` verifies: FV rebuilt from its {FRESHNESS_BITS} bits as the value "
        "nearest the node's",
        f"  clock, within ±{FV_WINDOW // 100} ms of it and newer than the last FV accepted, "
        "and the MAC equal",
        "  over exactly one frame of each expected id. A spoofed or replayed frame never moves",
        "  an actuator; the node reports refusals and intruders in ACT_HB (FaultFlags bit 4,",
        "  RxErrors), which the STM32 reports as the check `auth` on `act`.",
        "",
    ]
    return L


def _budget_section() -> list[str]:
    L: list[str] = [
        f"Budgets per {TICK_US // 1000} ms tick. UART 8N1: ⌊baud / 10 · 0.02⌋ bytes per",
        "direction. Worst tick: the largest per-tick sum over one second with the phases of",
        "the schedule, every event message charged to it; average: Σ size · f / 50.",
        "",
    ]
    for profile in (bd.DEFAULT_PROFILE, bd.FULL_PROFILE):
        L += [f"**UART, `{profile}` profile**", ""]
        rows = []
        for baud in UART_BAUDS:
            rep = bd.budget_report(bd.LinkConfig(baud=baud, profile=profile))
            for u in rep.uart:
                rows.append(
                    [
                        str(baud),
                        _DIR_LABEL[u.direction],
                        str(u.budget_bytes),
                        f"{u.worst_tick_bytes} (tick {u.worst_tick})",
                        _pct(u.worst_utilisation),
                        f"{u.average_tick_bytes:.1f}",
                        _pct(u.average_utilisation),
                        "yes" if u.fits else "**no**",
                        ", ".join(u.not_fitting) or "–",
                    ]
                )
        L += _table(
            [
                "Baud",
                "Direction",
                "Budget [B]",
                "Worst tick [B]",
                "Worst",
                "Average [B]",
                "Average",
                "Fits",
                "Not fitting",
            ],
            rows,
        )
        L += [""]
    L += ["**Per message, `default` profile** (bytes in the worst tick and on average):", ""]
    rep = bd.budget_report(bd.LinkConfig())
    rows = []
    for u in rep.uart:
        for r in u.rows:
            rows.append(
                [
                    _DIR_LABEL[u.direction],
                    r.key,
                    f"{r.rate_hz} Hz" + (" event" if r.event else f" @ tick {r.phase_tick}"),
                    str(r.frame_bytes),
                    str(r.worst_tick_bytes),
                    f"{r.average_bytes:.2f}",
                ]
            )
    L += _table(
        ["Direction", "Message", "Rate", "Frame [B]", "Worst tick [B]", "Average [B/tick]"], rows
    )
    full57 = bd.budget_report(bd.LinkConfig(baud=57_600, profile=bd.FULL_PROFILE))
    broken = [_DIR_LABEL[u.direction] for u in full57.uart if not u.fits]
    L += [
        "",
        "The `full` profile (everything at 50 Hz) at 57600 baud does not fit in: "
        + (", ".join(broken) or "none")
        + ". It is the built-in budget-violation case.",
        "",
        "**CAN bus** (worst-case bit stuffing, intermission included; each frame charged",
        "⌈20 ms / cycle⌉ times in the worst tick since the nodes are not synchronised):",
        "",
    ]
    rows = []
    for br in CAN_BITRATES:
        c = bd.can_budget(br)
        rows.append(
            [
                f"{br // 1000} k",
                str(c.budget_bits),
                str(c.worst_tick_bits),
                _pct(c.worst_load),
                f"{c.average_tick_bits:.0f}",
                _pct(c.average_load),
                "yes" if c.fits else "**no**",
            ]
        )
    L += _table(
        [
            "Bit rate",
            "Budget [bit]",
            "Worst tick [bit]",
            "Worst load",
            "Average [bit]",
            "Average load",
            "Fits",
        ],
        rows,
    )
    L += [
        "",
        "Receive queues (each node's software queue of "
        f"{bd.DEFAULT_RX_QUEUE_FRAMES} frames, drained once a tick;",
        "the frames its acceptance filter passes in the worst tick; a queue that overflows",
        "makes the schedule not fit, as the bits do):",
        "",
    ]
    L += _table(
        ["Node", "Frames in the worst tick", "Queue", "Fits", "Passes its filter"],
        [
            [q.node, str(q.frames), str(q.queue_frames), "yes" if q.fits else "**no**",
             ", ".join(q.messages)]
            for q in bd.rx_queues()
        ],
    )  # fmt: skip
    L += ["", "Per frame:", ""]
    c = bd.can_budget(1_000_000)
    L += _table(
        ["Id", "Message", "DLC", "Rate", "Frame [bit]", "Worst tick [bit]", "Average [bit/tick]"],
        [
            [
                f"0x{r.arbitration_id:03X}",
                r.name,
                str(r.dlc),
                f"{_g(r.rate_hz)} Hz",
                str(r.frame_bits),
                str(r.worst_tick_bits),
                f"{r.average_bits:.1f}",
            ]
            for r in c.rows
        ],
    )
    L += [""]
    return L


def render_icd() -> str:
    """The interface control document (Markdown) as the code and the DBC define it."""
    L: list[str] = [
        "# TASR links: interface control document",
        "",
        "Generated by `protocols/icd.py` (`tasr-fil icd --out docs/icd.md`); do not edit by",
        "hand: `tasr-fil icd --check docs/icd.md` and the test suite compare it with the code.",
        "",
        "## 1. Links",
        "",
    ]
    L += _table(
        ["Link", "Physical", "Protocol", "Endpoints"],
        [
            [
                "Jetson ↔ STM32",
                "UART 8N1, 115200 baud default",
                "MAVLink 2, `common` dialect, signed",
                "Jetson (companion, planner) ↔ STM32 (control firmware)",
            ],
            [
                "STM32 ↔ plant",
                "classic CAN 2.0A, 1 Mbit/s default",
                f"`{DBC_NAME}`, E2E CRC-8 + counter",
                "STM32, ACT (ESCs, servos), IMU, DEPTH (pressure sensor), DVL (velocity log)",
            ],
        ],
    )
    L += [
        "",
        "## 2. Frames, units, number formats",
        "",
        "- World frame of the project: x, y horizontal, z up (depth = −z), yaw θ",
        "  counter-clockwise from x. MAVLink LOCAL_NED is z down. The one mapping",
        "  (`protocols/ned.py`) turns the world by π about x, so our x is north and our y west:",
        "  **x_ned = x, y_ned = −y, z_ned = −z, yaw_ned = −θ**; velocities and accelerations",
        "  like positions, yaw rate like yaw (r_ned = −r). It is a proper rotation, its own",
        "  inverse, and only flips signs, so it is exact in float32.",
        "- MAVLink floats are float32: a value comes back as float32(value), relative error",
        "  ≤ 2⁻²⁴ ≈ 6e-8 (3.1e-5 m at 1000 m; 1.2e-6 rad at a continuous yaw of 21 rad after",
        "  100 s of the spiral). Round trips are exact for float32-representable values.",
        "- Times are integer µs. `time_boot_ms` fields carry ⌊t_us / 1000⌋ mod 2³² (control",
        "  ticks are whole ms, so they survive exactly); `usec`/`time_usec` carry µs (uint64,",
        "  SERVO_OUTPUT_RAW uint32).",
        "- CAN signals are raw integers: pulse widths in µs, yaw in 1e-4 rad, yaw rate in",
        "  1e-4 rad/s, depth in 0.1 mm, DVL velocities in 0.1 mm/s. Physical → raw rounds half",
        "  away from zero (C `lround`), saturating at the DBC range.",
        "- Sensor resolution against the frames (`sensors.*_quantization_*`): 0 is an ideal",
        "  sensor, which the frame rounds to its LSB; any other value must be a whole multiple",
        "  of the LSB of the frame that carries the reading in the modes with links (refused",
        "  otherwise, naming the LSB), so that the reading is quantized alike with links and",
        "  without (in-process). The position fix is float32 on the UART: no fixed LSB, any",
        "  resolution is honoured and float32 rounds it.",
        "",
        "## 3. UART: MAVLink 2",
        "",
    ]
    L += _mavlink_section()
    L += ["## 4. CAN bus", ""]
    L += _can_section()
    L += ["## 5. Per-tick budgets", ""]
    L += _budget_section()
    L += [
        "## 6. Log formats",
        "",
        "- MAVLink tlog: records of an 8-byte big-endian timestamp [µs] followed by one raw",
        "  frame (`protocols.logformats.tlog_record`); `pymavlink.mavutil` reads it.",
        "- candump `-l` log: `(1.234567) can0 123#DEADBEEF` (`candump_line`,",
        "  `parse_candump_line`); `can.LogReader` and `python -m cantools decode` read it.",
        "",
    ]
    return "\n".join(L)
