"""Rate schedules and per-tick link budgets at the 0.02 s control period.

UART (one budget per direction): ``uart_budget_bytes(baud)`` whole bytes a tick (115200 8N1
→ 230 B). Each message of a schedule has a rate that divides 50 Hz (or is a multiple of
it) and a phase: a periodic message at f ≤ 50 Hz is sent in ticks k with
k ≡ phase (mod 50/f); one at f = n·50 Hz is sent n times every tick. Two figures per
direction:

- worst tick: the largest sum of real frame lengths over the 50 ticks of one second
  (phases respected, since one sender schedules its own messages), plus every event
  message (COMMAND_LONG, COMMAND_ACK) charged ⌈f/50⌉ times, since an event can fall in
  any tick. "Fits" means the worst tick fits.
- average tick: Σ size · f / 50 (what the link carries over a second).

Frame sizes are ``len(frame)`` of a worst-case-content frame (no trailing zeros to trim),
signed where the signing policy signs.

CAN: the nodes send independently, so phases cannot be relied on: the worst tick charges
every frame ⌈20 ms / cycle⌉ times at its worst-case stuffed length
(``can_frame_bits``); the average charges 20 ms / cycle. Frames are taken in arbitration
order (lowest id first): those past the budget are the ones that do not fit. Each receiving
node drains its software receive queue once a tick: the frames its acceptance filter passes
(its DBC receive list, and extra traffic on those ids) in the worst tick must fit the queue,
or the schedule does not fit either.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache

from pymavlink.dialects.v20 import common as mavlink2

from protocols.can_codec import CanDatabase, load_database
from protocols.errors import BudgetError, ProtocolError
from protocols.mavlink_codec import (
    DEFAULT_SIGNED,
    JETSON_COMPONENT_ID,
    JETSON_SYSTEM_ID,
    STM32_COMPONENT_ID,
    STM32_SYSTEM_ID,
    Direction,
    MavlinkEncoder,
    SigningConfig,
)
from protocols.mavlink_messages import (
    Attitude,
    CommandAck,
    CommandLong,
    DebugVect,
    Heartbeat,
    LocalPositionNed,
    MavMessage,
    PositionTargetLocalNed,
    ServoOutputRaw,
    SysStatus,
    VisionPositionEstimate,
)
from protocols.mavlink_world import LESO_DEBUG_NAME
from protocols.timing import TICK_US, can_budget_bits, can_frame_bits, uart_budget_bytes

TICKS_PER_SECOND = 1_000_000 // TICK_US  # 50 ticks of 20 ms
DEFAULT_PROFILE = "default"
FULL_PROFILE = "full"

# Schedule keys (message name, plus the port or debug name where one message has several uses)
HEARTBEAT = "HEARTBEAT"
SET_POSITION_TARGET = "SET_POSITION_TARGET_LOCAL_NED"
POSITION_FIX = "VISION_POSITION_ESTIMATE"
COMMAND_LONG = "COMMAND_LONG"
COMMAND_ACK = "COMMAND_ACK"
ATTITUDE = "ATTITUDE"
LOCAL_POSITION = "LOCAL_POSITION_NED"
SERVO_PORT0 = "SERVO_OUTPUT_RAW port 0"
SERVO_PORT1 = "SERVO_OUTPUT_RAW port 1"
SYS_STATUS = "SYS_STATUS"
LESO_DEBUG = f"DEBUG_VECT {LESO_DEBUG_NAME}"

_BIG = 987.654  # a float with four non-zero bytes in float32
_SMALL = 0.123


def worst_case_record(key: str, direction: Direction) -> MavMessage:
    """A record of ``key`` with the largest content the project sends (nothing trimmed)."""
    j2s = direction is Direction.JETSON_TO_STM32
    records: dict[str, MavMessage] = {
        HEARTBEAT: Heartbeat(
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER if j2s else mavlink2.MAV_TYPE_SUBMARINE,
            mavlink2.MAV_AUTOPILOT_INVALID if j2s else mavlink2.MAV_AUTOPILOT_GENERIC,
            0xFF,
            0xFFFF_FFFF,
            mavlink2.MAV_STATE_ACTIVE,
        ),
        SET_POSITION_TARGET: PositionTargetLocalNed(
            0xFFFF_FFFF,
            _BIG,
            _BIG,
            _BIG,
            9.87,
            9.87,
            9.87,
            49.9,
            49.9,
            49.9,
            _BIG,
            19.9,
            STM32_SYSTEM_ID,
            STM32_COMPONENT_ID,
        ),
        POSITION_FIX: VisionPositionEstimate(0xFFFF_FFFF_FFFF, _BIG, _BIG, _BIG),
        COMMAND_LONG: CommandLong(
            STM32_SYSTEM_ID,
            STM32_COMPONENT_ID,
            mavlink2.MAV_CMD_DO_SET_MODE,
            255,
            1.0,
            float((1 << 24) - 1),
        ),
        COMMAND_ACK: CommandAck(
            mavlink2.MAV_CMD_DO_SET_MODE,
            mavlink2.MAV_RESULT_DENIED,
            JETSON_SYSTEM_ID,
            JETSON_COMPONENT_ID,
            100,
            -1,
        ),
        ATTITUDE: Attitude(0xFFFF_FFFF, _SMALL, _SMALL, 3.14, _SMALL, _SMALL, 19.9),
        LOCAL_POSITION: LocalPositionNed(0xFFFF_FFFF, _BIG, _BIG, _BIG, 9.87, 9.87, 9.87),
        SERVO_PORT0: ServoOutputRaw(0xFFFF_FFFF, 0, (2500,) * 16),
        SERVO_PORT1: ServoOutputRaw(0xFFFF_FFFF, 1, (2500, 2500) + (0,) * 14),
        SYS_STATUS: SysStatus(
            0xFFFF_FFFF,
            0xFFFF_FFFF,
            0xFFFF_FFFF,
            1000,
            10000,
            0xFFFF,
            0xFFFF,
            0xFFFF,
            0xFFFF,
            0xFFFF,
        ),
        LESO_DEBUG: DebugVect(LESO_DEBUG_NAME, 0xFFFF_FFFF_FFFF_FFFF, _BIG, _BIG, _BIG),
    }
    if key not in records:
        raise ProtocolError(f"schedule key {key!r} is not allowed: one of {sorted(records)}")
    return records[key]


@cache
def frame_size(key: str, direction: Direction, signed: bool) -> int:
    """``len(frame)`` [B] of the worst-case frame of ``key``, signed or not."""
    rec = worst_case_record(key, direction)
    enc = MavlinkEncoder(1, 1, SigningConfig(), ())
    return len(enc.encode(rec, 0, validate=False, sign=signed))


@dataclass(frozen=True, slots=True)
class ScheduleEntry:
    """One message of a rate schedule (a row of the ICD's message table)."""

    key: str  # schedule key, e.g. "SERVO_OUTPUT_RAW port 0"
    direction: Direction
    rate_hz: int  # [Hz] periodic rate, or the maximum rate of an event message
    phase_tick: int = 0  # tick of the period the message goes out in (periodic only)
    event: bool = False  # sent on demand; charged to every tick in the worst case

    def __post_init__(self) -> None:
        f = self.rate_hz
        if f <= 0 or not (TICKS_PER_SECOND % f == 0 or f % TICKS_PER_SECOND == 0):
            raise ProtocolError(
                f"{self.key}: rate {f} Hz is not allowed: a divisor of 50 Hz (1, 2, 5, 10, "
                "25, 50) or a multiple of 50 Hz"
            )
        if not 0 <= self.phase_tick < self.period_ticks:
            raise ProtocolError(
                f"{self.key}: phase_tick {self.phase_tick} is not allowed: "
                f"0..{self.period_ticks - 1} at {f} Hz"
            )
        worst_case_record(self.key, self.direction)  # the key must be known

    @property
    def period_ticks(self) -> int:
        """Ticks between two sends (1 at 50 Hz and above)."""
        return max(1, TICKS_PER_SECOND // self.rate_hz)

    @property
    def per_send_tick(self) -> int:
        """Frames in a tick it is sent in (rate / 50 Hz above 50 Hz, else 1)."""
        return max(1, self.rate_hz // TICKS_PER_SECOND)

    def count_in_tick(self, k: int) -> int:
        """Frames of this message in tick ``k`` (events: the worst case, every tick)."""
        if self.event or k % self.period_ticks == self.phase_tick:
            return self.per_send_tick
        return 0


def _entries(
    direction: Direction, rows: Sequence[tuple[str, int, int, bool]]
) -> tuple[ScheduleEntry, ...]:
    return tuple(ScheduleEntry(k, direction, f, ph, ev) for k, f, ph, ev in rows)


_J, _S = Direction.JETSON_TO_STM32, Direction.STM32_TO_JETSON

# (key, rate_hz, phase_tick, event), in send-priority order within a tick.
PROFILES: dict[str, tuple[ScheduleEntry, ...]] = {
    DEFAULT_PROFILE: _entries(
        _J,
        [
            (SET_POSITION_TARGET, 50, 0, False),
            (POSITION_FIX, 50, 0, False),
            (COMMAND_LONG, 1, 0, True),
            (HEARTBEAT, 1, 0, False),
        ],
    )
    + _entries(
        _S,
        [
            (COMMAND_ACK, 1, 0, True),
            (HEARTBEAT, 1, 0, False),
            (ATTITUDE, 10, 0, False),
            (LOCAL_POSITION, 10, 1, False),
            (SERVO_PORT0, 10, 2, False),
            (SERVO_PORT1, 10, 2, False),
            (LESO_DEBUG, 10, 3, False),
            (SYS_STATUS, 1, 4, False),
        ],
    ),
    FULL_PROFILE: _entries(
        _J,
        [
            (SET_POSITION_TARGET, 50, 0, False),
            (POSITION_FIX, 50, 0, False),
            (COMMAND_LONG, 50, 0, True),
            (HEARTBEAT, 50, 0, False),
        ],
    )
    + _entries(
        _S,
        [
            (COMMAND_ACK, 50, 0, True),
            (HEARTBEAT, 50, 0, False),
            (ATTITUDE, 50, 0, False),
            (LOCAL_POSITION, 50, 0, False),
            (SERVO_PORT0, 50, 0, False),
            (SERVO_PORT1, 50, 0, False),
            (LESO_DEBUG, 50, 0, False),
            (SYS_STATUS, 50, 0, False),
        ],
    ),
}


def schedule(profile: str) -> tuple[ScheduleEntry, ...]:
    """The rate schedule of a telemetry profile (``"default"`` or ``"full"``)."""
    try:
        return PROFILES[profile]
    except KeyError:
        raise ProtocolError(
            f"telemetry profile {profile!r} is not allowed: one of {sorted(PROFILES)}"
        ) from None


def signed_keys(direction: Direction, signing: bool = True) -> frozenset[str]:
    """Schedule keys signed by the default policy (none when signing is off)."""
    if not signing:
        return frozenset()
    return frozenset(
        k
        for k in (
            HEARTBEAT,
            SET_POSITION_TARGET,
            POSITION_FIX,
            COMMAND_LONG,
            COMMAND_ACK,
            ATTITUDE,
            LOCAL_POSITION,
            SERVO_PORT0,
            SERVO_PORT1,
            SYS_STATUS,
            LESO_DEBUG,
        )
        if k.split(" ")[0] in DEFAULT_SIGNED[direction]
    )


@dataclass(frozen=True, slots=True)
class ExtraCanTraffic:
    """Other traffic sharing the CAN bus (a frame the DBC does not define)."""

    name: str
    arbitration_id: int  # its priority on the bus
    dlc: int  # [B]
    rate_hz: float  # [Hz]
    extended: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ProtocolError(
                f"extra CAN traffic {self.name}: rate {self.rate_hz} Hz must be > 0"
            )
        can_frame_bits(self.dlc, self.extended)  # validates the DLC


DEFAULT_RX_QUEUE_FRAMES = 16  # [frames] each CAN node's software receive queue


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """What the budget is computed for."""

    baud: int = 115_200  # [bit/s] UART, both directions
    can_bitrate: int = 1_000_000  # [bit/s]
    profile: str = DEFAULT_PROFILE
    extra_can: tuple[ExtraCanTraffic, ...] = ()
    bits_per_byte: int = 10  # 8N1
    signing: bool = True  # sign the default set (13 B more a signed frame)
    can_rx_queue_frames: int = DEFAULT_RX_QUEUE_FRAMES  # [frames] drained once a tick


@dataclass(frozen=True, slots=True)
class MessageLoad:
    """Budget row of one scheduled message."""

    key: str
    rate_hz: int
    phase_tick: int
    event: bool
    signed: bool
    frame_bytes: int  # [B] worst-case len(frame)
    worst_tick_bytes: int  # [B] its share of the worst tick
    average_bytes: float  # [B/tick]


@dataclass(frozen=True, slots=True)
class UartBudget:
    """Per-tick budget of one UART direction."""

    direction: Direction
    baud: int
    budget_bytes: int  # [B/tick]
    worst_tick: int  # index (0..49) of the worst tick
    worst_tick_bytes: int  # [B]
    average_tick_bytes: float  # [B]
    rows: tuple[MessageLoad, ...]
    not_fitting: tuple[str, ...]  # keys past the budget in the worst tick (send order)

    @property
    def fits(self) -> bool:
        """The worst tick fits the budget."""
        return self.worst_tick_bytes <= self.budget_bytes

    @property
    def worst_utilisation(self) -> float:
        """Worst tick / budget."""
        return self.worst_tick_bytes / self.budget_bytes if self.budget_bytes else math.inf

    @property
    def average_utilisation(self) -> float:
        """Average tick / budget."""
        return self.average_tick_bytes / self.budget_bytes if self.budget_bytes else math.inf


@dataclass(frozen=True, slots=True)
class CanLoad:
    """Budget row of one CAN frame type."""

    name: str
    arbitration_id: int
    dlc: int
    rate_hz: float
    frame_bits: int  # worst-case stuffed bits, intermission included
    worst_tick_bits: int
    average_bits: float


@dataclass(frozen=True, slots=True)
class RxQueueLoad:
    """Frames one node's acceptance filter passes in the worst tick, against its queue."""

    node: str
    frames: int  # [frames] in the worst tick
    queue_frames: int  # [frames] its software receive queue, drained once a tick
    messages: tuple[str, ...]  # what passes its filter (DBC receive list, extra traffic)

    @property
    def fits(self) -> bool:
        """The worst tick's frames fit the queue."""
        return self.frames <= self.queue_frames


@dataclass(frozen=True, slots=True)
class CanBudget:
    """Per-tick bus load of the CAN bus, and each receiver's queue."""

    bitrate: int
    budget_bits: int  # [bit/tick]
    worst_tick_bits: int
    average_tick_bits: float
    rows: tuple[CanLoad, ...]  # arbitration order
    not_fitting: tuple[str, ...]  # frames past the bit budget, then queues that overflow
    queues: tuple[RxQueueLoad, ...] = ()  # one per receiving node, DBC node order

    @property
    def fits(self) -> bool:
        """The worst tick fits the bus and every receiver's queue."""
        return self.worst_tick_bits <= self.budget_bits and all(q.fits for q in self.queues)

    @property
    def worst_load(self) -> float:
        """Worst-tick bus load (fraction of the bit times of a tick)."""
        return self.worst_tick_bits / self.budget_bits if self.budget_bits else math.inf

    @property
    def average_load(self) -> float:
        """Average bus load."""
        return self.average_tick_bits / self.budget_bits if self.budget_bits else math.inf


@dataclass(frozen=True, slots=True)
class BudgetReport:
    """Whether every link direction fits its per-tick budget, and what does not."""

    config: LinkConfig
    uart: tuple[UartBudget, ...]  # Jetson → STM32, STM32 → Jetson
    can: CanBudget
    notes: tuple[str, ...] = field(default=())

    @property
    def fits(self) -> bool:
        """Every direction fits."""
        return self.can.fits and all(u.fits for u in self.uart)

    def violations(self) -> list[str]:
        """One line per direction that does not fit, naming the messages past the budget."""
        out = [
            f"UART {u.direction.value} at {u.baud} baud: worst tick {u.worst_tick_bytes} B > "
            f"{u.budget_bytes} B; not fitting: {', '.join(u.not_fitting)}"
            for u in self.uart
            if not u.fits
        ]
        c = self.can
        if c.worst_tick_bits > c.budget_bits:
            late = [n for n in c.not_fitting if not n.endswith(_QUEUE_SUFFIX)]
            out.append(
                f"CAN at {c.bitrate} bit/s: worst tick {c.worst_tick_bits} bit > "
                f"{c.budget_bits} bit; not fitting: {', '.join(late)}"
            )
        out += [
            f"CAN {q.node} receive queue: {q.frames} frames in the worst tick > {q.queue_frames}"
            for q in c.queues
            if not q.fits
        ]
        return out

    def raise_if_violated(self) -> None:
        """Raise BudgetError listing every violation."""
        v = self.violations()
        if v:
            raise BudgetError("; ".join(v))


def uart_budget(
    entries: Sequence[ScheduleEntry],
    direction: Direction,
    baud: int,
    bits_per_byte: int = 10,
    signing: bool = True,
) -> UartBudget:
    """Worst-tick and average bytes of one UART direction for a schedule."""
    budget = uart_budget_bytes(baud, bits_per_byte)
    mine = [e for e in entries if e.direction is direction]
    signed = signed_keys(direction, signing)
    sizes = [frame_size(e.key, direction, e.key in signed) for e in mine]
    per_tick = [
        sum(e.count_in_tick(k) * s for e, s in zip(mine, sizes, strict=True))
        for k in range(TICKS_PER_SECOND)
    ]
    worst = max(range(TICKS_PER_SECOND), key=lambda k: (per_tick[k], -k)) if mine else 0
    rows = tuple(
        MessageLoad(
            e.key,
            e.rate_hz,
            e.phase_tick,
            e.event,
            e.key in signed,
            s,
            e.count_in_tick(worst) * s,
            s * e.rate_hz / TICKS_PER_SECOND,
        )
        for e, s in zip(mine, sizes, strict=True)
    )
    acc, late = 0, []
    for r in rows:
        acc += r.worst_tick_bytes
        if r.worst_tick_bytes and acc > budget:
            late.append(r.key)
    return UartBudget(
        direction,
        baud,
        budget,
        worst,
        per_tick[worst] if mine else 0,
        sum(r.average_bytes for r in rows),
        rows,
        tuple(late),
    )


_QUEUE_SUFFIX = " receive queue"  # a not_fitting entry naming a node's overflowing queue


def rx_queues(
    extra: Sequence[ExtraCanTraffic] = (),
    queue_frames: int = DEFAULT_RX_QUEUE_FRAMES,
    db: CanDatabase | None = None,
) -> tuple[RxQueueLoad, ...]:
    """Each receiving node's worst tick: ⌈20 ms / cycle⌉ frames of every message its
    acceptance filter passes (its DBC receive list, and ``extra`` traffic on those ids)."""
    database = load_database() if db is None else db
    nodes = sorted({r for m in database.messages for r in m.receivers})
    out = []
    for node in nodes:
        mine = [m for m in database.messages if node in m.receivers]
        ids = {m.frame_id for m in mine}
        frames = sum(math.ceil(TICK_US / (m.cycle_time_ms * 1000) - 1e-12) for m in mine)
        names = [m.name for m in mine]
        for x in extra:
            if not x.extended and x.arbitration_id in ids:
                frames += math.ceil(x.rate_hz / TICKS_PER_SECOND - 1e-12)
                names.append(x.name)
        out.append(RxQueueLoad(node, frames, queue_frames, tuple(names)))
    return tuple(out)


def can_budget(
    bitrate: int,
    extra: Sequence[ExtraCanTraffic] = (),
    db: CanDatabase | None = None,
    rx_queue_frames: int = DEFAULT_RX_QUEUE_FRAMES,
) -> CanBudget:
    """Worst-tick and average bus load of the DBC's frames plus ``extra`` traffic, and the
    receivers' queues."""
    database = load_database() if db is None else db
    budget = can_budget_bits(bitrate)
    items: list[tuple[int, str, int, float, bool]] = [
        (m.frame_id, m.name, m.dlc, 1000.0 / m.cycle_time_ms, False) for m in database.messages
    ]
    items += [(x.arbitration_id, x.name, x.dlc, x.rate_hz, x.extended) for x in extra]
    rows = []
    for fid, name, dlc, rate, ext in sorted(items, key=lambda t: (t[0], t[1])):
        bits = can_frame_bits(dlc, ext)
        per_tick = rate / TICKS_PER_SECOND
        rows.append(
            CanLoad(name, fid, dlc, rate, bits, math.ceil(per_tick - 1e-12) * bits, per_tick * bits)
        )
    acc, late = 0, []
    for r in rows:
        acc += r.worst_tick_bits
        if acc > budget:
            late.append(r.name)
    queues = rx_queues(extra, rx_queue_frames, database)
    late += [f"{q.node}{_QUEUE_SUFFIX}" for q in queues if not q.fits]
    return CanBudget(
        bitrate,
        budget,
        sum(r.worst_tick_bits for r in rows),
        sum(r.average_bits for r in rows),
        tuple(rows),
        tuple(late),
        queues,
    )


DEFAULT_CONFIG = LinkConfig()


def budget_report(config: LinkConfig = DEFAULT_CONFIG) -> BudgetReport:
    """Budgets of both UART directions and the CAN bus for a configuration."""
    entries = schedule(config.profile)
    uart = tuple(
        uart_budget(entries, d, config.baud, config.bits_per_byte, config.signing)
        for d in (Direction.JETSON_TO_STM32, Direction.STM32_TO_JETSON)
    )
    return BudgetReport(
        config,
        uart,
        can_budget(
            config.can_bitrate, config.extra_can, rx_queue_frames=config.can_rx_queue_frames
        ),
    )
