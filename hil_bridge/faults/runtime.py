"""The faults of one run: scheduled from the scenario, installed on the emulator's side.

:class:`FaultRuntime` is built by a mode from the scenario (its ``fault`` tables and the
``faults.*`` aliases). The composition root hands it the world's ports and sensors to wrap
(:class:`~hil_bridge.assembly.WorldFaults`) and the assembled world; the lockstep mode
also hands it its rig (the scheduler, the CAN bus, the firmware and the Jetson) for the
faults only virtual time can model (bus faults, node events). Each fault gets its own
random stream, ``default_rng([seed, 16 + index])``, so adding one shifts no other.

With a ground-station endpoint it also applies faults live: MAV_CMD_INJECT_FAILURE
(failure unit, type, instance) names a catalogue entry, which starts at once and lasts
until a FAILURE_TYPE_OK for the same unit; the endpoint answers COMMAND_ACK as PX4 does
(ACCEPTED, or UNSUPPORTED for what the catalogue lacks).
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from hil_bridge.faults.catalogue import BY_NAME, CATALOGUE, TYPE_OK, by_mavlink
from hil_bridge.faults.hooks import (
    FaultDisturbance,
    FaultyCanPort,
    FaultyClock,
    FaultySensor,
    FaultyUart,
    PlantHook,
    Stm32Clock,
    Window,
    seeded,
)
from hil_bridge.faults.model import Entry, FaultSpec, FaultValue
from hil_bridge.faults.records import FaultRecord, detections_of, fault_records
from hil_bridge.faults.table import alias_specs

if TYPE_CHECKING:
    from firmware_py.jetson.node import JetsonNode
    from firmware_py.stm32.app import FirmwareApp
    from firmware_py.stm32.hal import Clock
    from hil_bridge.assembly import Sensors, World, WorldPorts
    from hil_bridge.config import Config
    from hil_bridge.plant_node import PlantNode
    from hil_bridge.ports.can_emulated import EmulatedCanBus
    from hil_bridge.scheduler import Scheduler

FAULT_STREAM = 16  # fault i draws from default_rng([seed, 16 + i]) (assembly: streams < 8)
MAV_RESULT_ACCEPTED = 0  # MAVLink common MAV_RESULT
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3


@dataclass(eq=False)
class ActiveFault:
    """One fault of the run, installed: its schedule, entry, window and random stream."""

    spec: FaultSpec
    entry: Entry
    index: int  # position in the run's faults (its random stream is 16 + index)
    window: Window
    rng: np.random.Generator
    origin: str


class LockstepRig(Protocol):
    """What the lockstep-only faults act on (``modes.lockstep.LockstepRig``)."""

    sched: Scheduler
    bus: EmulatedCanBus
    jetson: JetsonNode
    app: FirmwareApp
    plant_node: PlantNode

    def replace_app(self, app: FirmwareApp) -> None: ...
    def replace_jetson(self, jetson: JetsonNode) -> None: ...


class Injector(ABC):
    """Applies one catalogue entry on the emulator's side (see :mod:`hil_bridge.faults.
    injectors`). ``side`` is "world" (any mode with a world: wrappers around its ports,
    sensors and plant) or "lockstep" (needs the scheduler, the bus or the nodes)."""

    side: ClassVar[str] = "world"

    def __init__(self, fault: ActiveFault) -> None:
        self.fault = fault
        self.window = fault.window
        self.spec = fault.spec

    @abstractmethod
    def install(self, rt: FaultRuntime) -> None:
        """Attach to the hook points of ``rt`` (or schedule on its lockstep rig)."""


def injector_class(entry: Entry) -> type[Injector]:
    """The injector class an entry names (``injectors.SensorFault``), imported on use."""
    module_name, _, class_name = entry.injector.rpartition(".")
    module = importlib.import_module(f"hil_bridge.faults.{module_name}")
    cls = getattr(module, class_name)
    assert isinstance(cls, type) and issubclass(cls, Injector)
    return cls


@dataclass
class FaultRuntime:
    """The faults of one run and the hook points they act through (see the module doc)."""

    cfg: Config
    specs: tuple[FaultSpec, ...]
    live: bool  # a ground station may inject faults during the run
    applied: list[ActiveFault] = field(default_factory=list)
    # fix, yaw, depth, velocity
    sensors: dict[str, FaultySensor[Any]] = field(default_factory=dict)
    uart: FaultyUart | None = None
    can_ports: dict[str, FaultyCanPort] = field(default_factory=dict)  # act, imu, depth, dvl
    jetson_clock: FaultyClock | None = None
    plant_hook: PlantHook | None = None
    disturbance: FaultDisturbance | None = None
    world: World | None = None
    ports: WorldPorts | None = None
    rig: LockstepRig | None = None
    down: dict[str, list[Window]] = field(default_factory=dict)  # node name → windows
    aborts: list[ActiveFault] = field(default_factory=list)
    overruns: list[Any] = field(default_factory=list)  # the tick-overrun injectors
    stm32_clock: Stm32Clock | None = None  # the firmware's clock, when a tick may overrun
    retired_apps: list[FirmwareApp] = field(default_factory=list)  # before each reset
    _pending: list[ActiveFault] = field(default_factory=list)

    @classmethod
    def for_config(cls, cfg: Config) -> FaultRuntime | None:
        """The runtime of ``cfg``'s faults, or None when it has none and no ground station
        (the run is then built exactly as without faults)."""
        specs = (*alias_specs(cfg), *cfg.fault)
        live = bool(cfg.gcs.url) and cfg.mode in ("lockstep", "realtime")
        if not specs and not live:
            return None
        rt = cls(cfg, tuple(specs), live)
        for i, spec in enumerate(specs):
            rt._pending.append(rt._activate(spec, i, spec.origin))
        return rt

    def _activate(self, spec: FaultSpec, index: int, origin: str) -> ActiveFault:
        entry = BY_NAME[spec.name]
        return ActiveFault(
            spec,
            entry,
            index,
            Window(spec.start_us, spec.end_us),
            seeded(self.cfg.seed, FAULT_STREAM + index),
            origin or f"fault[{index}]",
        )

    # --- what the composition root asks (assembly.WorldFaults) --------------------------------

    def wrap_ports(self, ports: WorldPorts) -> WorldPorts:
        """The world's ports behind the fault wrappers (the Jetson's UART and clock, the
        plant nodes' CAN ports)."""
        self.uart = FaultyUart(ports.jetson_uart, ports.clock)
        self.jetson_clock = FaultyClock(ports.clock)
        for name in ("act", "imu", "depth", "dvl"):
            self.can_ports[name] = FaultyCanPort(getattr(ports, f"{name}_can"), ports.clock)
        wrapped = replace(
            ports,
            jetson_uart=self.uart,
            jetson_clock=self.jetson_clock,
            act_can=self.can_ports["act"],
            imu_can=self.can_ports["imu"],
            depth_can=self.can_ports["depth"],
            dvl_can=self.can_ports["dvl"],
        )
        self.ports = wrapped
        return wrapped

    def wrap_sensors(self, sensors: Sensors) -> Sensors:
        """The sensors behind fault wrappers."""
        fix, depth, imu, dvl = (
            FaultySensor(sensors.position),
            FaultySensor(sensors.depth),
            FaultySensor(sensors.imu),
            FaultySensor(sensors.dvl),
        )
        self.sensors = {"fix": fix, "depth": depth, "yaw": imu, "velocity": dvl}
        return replace(sensors, position=fix, depth=depth, imu=imu, dvl=dvl)

    def attach(self, world: World) -> None:
        """The assembled world: the plant hook, added disturbances, the ground station's
        live injection, and every world-side fault installed."""
        self.world = world
        self.plant_hook = PlantHook()
        world.plant_node.step_hook = self.plant_hook
        if any(BY_NAME[s.name].target.startswith("env.") for s in self.specs):
            from sim_plant.disturbances import Sum  # noqa: PLC0415  # only with such a fault

            self.disturbance = FaultDisturbance()
            plant = world.plant_node.plant
            plant.disturbance = Sum(plant.disturbance, self.disturbance)
        gcs = self.ports.gcs if self.ports is not None else None
        if gcs is not None and self.live:
            gcs.on_inject_failure = self.inject_failure
        self._install(side="world")

    def attach_lockstep(self, rig: LockstepRig) -> None:
        """The lockstep rig: the faults that need the scheduler, the bus or the nodes."""
        self.rig = rig
        self._install(side="lockstep")

    def _install(self, side: str) -> None:
        for fault in list(self._pending):
            cls = injector_class(fault.entry)
            if cls.side != side:
                continue
            cls(fault).install(self)
            self._pending.remove(fault)
            self.applied.append(fault)
        self.applied.sort(key=lambda f: f.index)

    # --- what the modes ask while the run goes ------------------------------------------------

    def wrap_stm32_clock(self, clock: Clock) -> Clock:
        """The firmware's clock: stretched within a tick when a fault makes ticks overrun."""
        if not any(s.target == "stm32" and s.kind in ("overrun", "hang") for s in self.specs):
            return clock
        self.stm32_clock = Stm32Clock(clock)
        return self.stm32_clock

    def stm32_tick_starts(self, t_us: int) -> bool:
        """True when the firmware's tick due at ``t_us`` runs (False: the one before is
        still running, or the watchdog is about to reset the STM32)."""
        if self.stm32_clock is not None:
            self.stm32_clock.stretch_us = 0
        return all(o.tick_starts(t_us) for o in self.overruns)

    def node_down(self, name: str, t_us: int) -> bool:
        """True while node ``name`` (``jetson``) is down at ``t_us``."""
        return any(w.active(t_us) for w in self.down.get(name, ()))

    def abort_message(self, t_us: int) -> str | None:
        """Why the run stops at ``t_us`` (an abort fault due), or None."""
        for fault in self.aborts:
            if t_us >= fault.window.start_us:
                return f"run stopped at t = {t_us / 1e6:g} s ({fault.origin})"
        return None

    def firmware_apps(self) -> list[FirmwareApp]:
        """Every firmware app of the run, the ones a reset replaced first."""
        current = [self.rig.app] if self.rig is not None else []
        return [*self.retired_apps, *current]

    # --- live injection (MAV_CMD_INJECT_FAILURE) ----------------------------------------------

    def inject_failure(self, unit: int, failure_type: int, instance: int) -> int:
        """Apply (or clear, FAILURE_TYPE_OK) a catalogue fault now; the MAV_RESULT.

        ``instance`` 0 means every instance (PX4); for jets and servos it picks the index.
        """
        assert self.ports is not None
        t_us = self.ports.clock.micros()
        if failure_type == TYPE_OK:
            targets = {e.target for e in CATALOGUE if e.mavlink and e.mavlink[0] == unit}
            if not targets:
                return MAV_RESULT_UNSUPPORTED
            for fault in self.applied:
                if fault.entry.target in targets and fault.origin == "gcs":
                    fault.window.close(t_us)
            return MAV_RESULT_ACCEPTED
        entry = by_mavlink(unit, failure_type)
        if entry is None:
            return MAV_RESULT_UNSUPPORTED
        cls = injector_class(entry)
        if cls.side != "world" or self.cfg.mode not in entry.modes:
            return MAV_RESULT_UNSUPPORTED
        if any(getattr(self.cfg, k) != v for k, v in entry.requires):
            return MAV_RESULT_DENIED  # a catalogue fault this rig cannot have
        params: list[tuple[str, FaultValue]] = []
        for p in entry.params:
            value = p.default
            assert value is not None  # live faults have no required parameter (no file)
            if p.name == "index" and instance > 0:
                if p.maximum is not None and instance > p.maximum:
                    return MAV_RESULT_UNSUPPORTED
                value = instance
            params.append((p.name, value))
        spec = FaultSpec(entry.target, entry.kind, t_us / 1e6, None, tuple(params), "gcs")
        fault = self._activate(spec, len(self.specs) + len(self.applied), "gcs")
        fault.window = Window(t_us, None)
        cls(fault).install(self)
        self.applied.append(fault)
        return MAV_RESULT_ACCEPTED

    # --- what the summary asks ----------------------------------------------------------------

    def applied_windows(self, run_end_us: int) -> list[tuple[FaultSpec, Entry, int, int, str]]:
        """Every fault that was applied: (spec, entry, start [µs], end [µs], origin)."""
        return applied_windows(self.applied, run_end_us)

    def records(self, states: Sequence[tuple[int, str]], apps: Sequence[Any]) -> list[FaultRecord]:
        """The summary's ``faults``: one record per applied fault, from the firmware's
        per-tick (time [µs], state) and the apps' detections."""
        end = states[-1][0] if states else 0
        return fault_records(self.applied_windows(end), states, detections_of(apps))


def applied_windows(
    applied: Sequence[ActiveFault], run_end_us: int
) -> list[tuple[FaultSpec, Entry, int, int, str]]:
    """(spec, entry, start [µs], end [µs], origin) of faults, in the order they began."""
    out = []
    for f in sorted(applied, key=lambda f: (f.window.start_us, f.index)):
        end = f.window.end_us if f.window.end_us is not None else run_end_us
        out.append((f.spec, f.entry, f.window.start_us, min(end, run_end_us), f.origin))
    return out


__all__ = [
    "FAULT_STREAM",
    "ActiveFault",
    "FaultRuntime",
    "Injector",
    "LockstepRig",
    "injector_class",
]
