"""Loading a scenario: TOML (built-in or file) and ``--set`` overrides, validated once.

Every value is checked against its declaration (type, range, list shape); then the rules
that span keys (:func:`check_rules`): the substep divides the tick, the settle window and
the faults lie inside the run, the trajectory's parameters build a trajectory, the name is
a safe slug, a key a mode does not model keeps its default in that mode. Every refusal is
a :class:`~hil_bridge.errors.ScenarioError` naming the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import tomllib
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from hil_bridge.config.fields import ParamValue, check_value
from hil_bridge.config.sections import QEMU_MODES, Config
from hil_bridge.config.table import PARAMS_BY_KEY, build, defaults, flatten
from hil_bridge.errors import ScenarioError
from hil_bridge.faults.table import check_faults, parse_shorthand

TICK_US = 20_000  # [µs] the control period the plant substep must divide
MAX_DEPTH = 8  # deepest table nesting a scenario may use (link.can.x is 3)
DEFAULT_SETTLE_S = 20.0  # [s] the paper's settled window start
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
WIRE_MODES = ("lockstep", "realtime")  # the modes whose sensor readings cross the CAN bus
# the resolution keys of the sensors whose readings a CAN frame carries: (message, signals)
WIRE_RESOLUTION = {
    "sensors.yaw_quantization_rad": ("IMU_YAW", ("Yaw",)),
    "sensors.yaw_rate_quantization_rad_s": ("IMU_YAW", ("YawRate",)),
    "sensors.depth_quantization_m": ("DEPTH", ("Depth",)),
    "sensors.dvl_quantization_m_s": ("DVL_VEL", ("Surge", "Heave")),
}


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    root = resources.files("hil_bridge") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _unknown(key: str, where: str) -> ScenarioError:
    close = difflib.get_close_matches(key, PARAMS_BY_KEY, n=3)
    hint = f"did you mean {', '.join(close)}?" if close else "see `tasr-fil params`"
    return ScenarioError(key, "(unknown key)", f"a declared parameter; {hint}", where)


def _flatten(
    table: Mapping[str, Any], where: str, prefix: str = "", depth: int = 0
) -> dict[str, Any]:
    if depth > MAX_DEPTH:
        raise ScenarioError(
            prefix.rstrip("."), "(nested table)", f"at most {MAX_DEPTH} levels of tables", where
        )
    flat: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and dotted not in PARAMS_BY_KEY:
            flat.update(_flatten(value, where, dotted + ".", depth + 1))
        else:
            flat[dotted] = value
    return flat


def validate_value(key: str, value: Any, where: str = "") -> ParamValue:
    """Check one value of a declared key; return it in its declared type."""
    p = PARAMS_BY_KEY.get(key)
    if p is None:
        raise _unknown(key, where)
    try:
        return check_value(p, value)
    except ScenarioError as exc:  # a table shape names its own key: fault[2].kind
        raise ScenarioError(exc.key, exc.value, exc.allowed, where) from None
    except ValueError as exc:
        detail = str(exc)
        allowed = p.allowed() if detail == p.allowed() else f"{p.allowed()} ({detail})"
        raise ScenarioError(key, value, allowed, where) from exc


def parse_override(text: str) -> tuple[str, ParamValue]:
    """Parse one ``--set key=value`` (the value is read as a TOML value, else as a string)."""
    if "=" not in text:
        raise ScenarioError(text, "(no '=')", "key=value, e.g. beta=5", "--set")
    key, raw = (part.strip() for part in text.split("=", 1))
    p = PARAMS_BY_KEY.get(key)
    if p is None:
        raise _unknown(key, "--set")
    try:
        value: Any = tomllib.loads(f"v = {raw}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        value = raw  # a bare word: a string choice such as controller=bsc
    if p.kind is str and not isinstance(value, str):
        value = raw
    return key, validate_value(key, value, "--set")


def from_mapping(table: Mapping[str, Any], source: str) -> Config:
    """Validate a parsed TOML table (nested tables or dotted keys) into a config."""
    values = defaults()
    for key, value in _flatten(table, source).items():
        values[key] = validate_value(key, value, source)
    return _checked(values, source, source)


def with_overrides(cfg: Config, overrides: Iterable[str]) -> Config:
    """A copy of ``cfg`` with ``--set key=value`` overrides applied (validated)."""
    values = flatten(cfg)
    given = False
    for text in overrides:
        key, value = parse_override(text)
        values[key] = value
        given = True
    return _checked(values, cfg.source, "--set") if given else cfg


def with_faults(cfg: Config, shorthands: Iterable[str]) -> Config:
    """A copy of ``cfg`` with ``--fault`` shorthands appended to its ``fault`` tables."""
    tables = [parse_shorthand(text) for text in shorthands]
    if not tables:
        return cfg
    values = flatten(cfg)
    values["fault"] = validate_value("fault", [*cfg.fault, *tables], "--fault")
    return _checked(values, cfg.source, "--fault")


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            "scenario", str(path), f"a UTF-8 text file (byte {exc.start} is not UTF-8)"
        ) from exc
    except OSError as exc:
        raise ScenarioError("scenario", str(path), f"a readable file ({exc.strerror})") from exc


def load(name_or_path: str) -> Config:
    """Load a built-in scenario by name, or a TOML file by path."""
    path = Path(name_or_path)
    names = builtin_names()
    if name_or_path in names and not path.exists():
        res = resources.files("hil_bridge") / "scenarios" / f"{name_or_path}.toml"
        text = res.read_text(encoding="utf-8")
        source = name_or_path
    else:
        if not path.is_file():
            raise ScenarioError(
                "scenario",
                name_or_path,
                f"a built-in name ({', '.join(names)}) or an existing .toml file",
            )
        text = _read_text(path)
        source = str(path)
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("scenario", source, f"valid TOML ({exc})") from exc
    except RecursionError as exc:
        raise ScenarioError("scenario", source, "TOML nested less deeply") from exc
    return from_mapping(table, source)


def _checked(values: dict[str, Any], source: str, where: str) -> Config:
    cfg = build(values, source)
    check_rules(cfg, where)
    return cfg


def run_duration_s(cfg: Config) -> float:
    """The run length: ``duration_s``, else the trajectory's default (spiral 100 s ...)."""
    if cfg.duration_s is not None:
        return cfg.duration_s
    return float(_planner(cfg, "").duration_s)


def trajectory_params(cfg: Config) -> dict[str, Any]:
    """The keyword parameters of the scenario's trajectory (see firmware_py.jetson)."""
    t = cfg.trajectory
    if t.kind == "helix":
        return {
            "radius_m": t.radius_m,
            "period_s": t.period_s,
            "climb_m_s": t.climb_m_s,
            "direction": t.direction,
            "center": t.center,
        }
    if t.kind == "waypoints":
        return {"points": list(t.waypoints), "speed_m_s": t.speed_m_s}
    if t.kind == "hover":
        x, y, z, theta = t.hold
        return {"x": x, "y": y, "z": z, "theta": theta}
    return {}


def _planner(cfg: Config, where: str) -> Any:
    from firmware_py.errors import FirmwareError  # noqa: PLC0415  # run machinery: lazily
    from firmware_py.jetson.planner import Planner  # noqa: PLC0415

    try:
        return Planner.from_name(
            cfg.trajectory.kind, duration_s=cfg.duration_s, **trajectory_params(cfg)
        )
    except (FirmwareError, ValueError) as exc:
        raise ScenarioError(
            f"trajectory ({cfg.trajectory.kind})",
            "(its parameters)",
            f"a valid trajectory: {exc}",
            where,
        ) from exc


def check_rules(cfg: Config, where: str = "") -> None:
    """The rules that span keys; raises :class:`ScenarioError` naming the keys."""
    if not NAME_RE.fullmatch(cfg.name) or cfg.name in (".", ".."):
        raise ScenarioError(
            "name",
            cfg.name,
            "a slug of 1 to 64 letters, digits, '.', '_' or '-' starting with a letter or "
            "digit (it names the output folder)",
            where,
        )
    if TICK_US % cfg.plant.substep_us:
        raise ScenarioError(
            "plant.substep_us",
            cfg.plant.substep_us,
            f"a divisor of the {TICK_US} µs tick (e.g. 500, 1000, 2000, 4000)",
            where,
        )
    start = cfg.clock.start
    if start:
        from protocols.errors import ProtocolError  # noqa: PLC0415  # run machinery: lazily
        from protocols.signing_time import parse_start  # noqa: PLC0415

        try:
            parse_start(start)
        except ProtocolError as exc:
            raise ScenarioError(
                "clock.start",
                start,
                "an ISO 8601 date or date-time from 2015-01-01 on, e.g. 2025-06-01 or "
                "2025-06-01T09:30:00Z (UTC unless it gives an offset)",
                where,
            ) from exc
    state = cfg.clock.state_dir
    if state and Path(state).exists() and not Path(state).is_dir():
        raise ScenarioError("clock.state_dir", state, "a directory (or one to create)", where)
    key = cfg.link.signing_key
    if key and not re.fullmatch(r"[0-9A-Fa-f]{64}", key):
        raise ScenarioError("link.signing_key", key, "64 hex digits (a 32-byte key) or ''", where)
    if cfg.mode in WIRE_MODES:
        _check_wire_resolution(cfg, where)
    if cfg.firmware == "float" and cfg.actuators != "ideal":
        raise ScenarioError(
            "actuators",
            cfg.actuators,
            "'ideal' with firmware = 'float' (the golden model has no allocation or PWM; "
            "use firmware = 'fixed' for the full actuator chain)",
            where,
        )
    if cfg.mode == "realtime" and not cfg.link.can.channel:
        raise ScenarioError(
            "link.can.channel", cfg.link.can.channel, "a non-empty channel name", where
        )
    duration = _planner(cfg, where).duration_s
    # the default window start (20 s) stands for short runs, whose settled RMS is n/a
    if cfg.settle_s >= duration and cfg.settle_s != DEFAULT_SETTLE_S:
        raise ScenarioError(
            "settle_s",
            cfg.settle_s,
            f"a time before the end of the run (duration_s = {duration:g} s)",
            where,
        )
    outage = cfg.faults.uart_outage
    if outage and outage[0] >= duration:
        raise ScenarioError(
            "faults.uart_outage",
            list(outage),
            f"a start before the end of the run (duration_s = {duration:g} s)",
            where,
        )
    stop = cfg.faults.stop_after_s
    if stop is not None and stop >= duration:
        raise ScenarioError(
            "faults.stop_after_s",
            stop,
            f"a time before the end of the run (duration_s = {duration:g} s)",
            where,
        )
    check_faults(cfg, duration, where)
    if cfg.firmware == "qemu" and cfg.mode not in QEMU_MODES:
        raise ScenarioError(
            "firmware",
            cfg.firmware,
            f"'float', 'fixed' or 'c' with mode = {cfg.mode!r} (the STM32 image under QEMU "
            f"runs on real time: use mode = {QEMU_MODES[0]!r})",
            where,
        )
    flat = flatten(cfg)
    for p in PARAMS_BY_KEY.values():
        if p.modes and cfg.mode not in p.modes and flat[p.key] != p.default:
            raise ScenarioError(
                p.key,
                flat[p.key],
                f"{p.default!r} with mode = {cfg.mode!r} (this key is modelled in "
                f"{' and '.join(p.modes)} mode only: use mode = {p.modes[0]!r})",
                where,
            )


def _check_wire_resolution(cfg: Config, where: str) -> None:
    """A sensor resolution the CAN frame cannot carry is refused: 0 (an ideal sensor, the
    frame rounds it to its LSB) or a whole multiple of the LSB, so that the reading is
    quantized alike with links and without (docs/icd.md, §2)."""
    from protocols.can_codec import load_database  # noqa: PLC0415  # run machinery: lazily

    db = load_database()
    for key, (message, signals) in WIRE_RESOLUTION.items():
        step: float = getattr(cfg.sensors, key.removeprefix("sensors."))
        if step == 0.0:
            continue
        for name in signals:
            sig = db.message(message).signal(name)
            n = step / sig.scale
            if round(n) < 1 or abs(n - round(n)) > 1e-6 * n:
                raise ScenarioError(
                    key,
                    step,
                    f"0 (an ideal sensor) or a whole multiple of the {message}.{name} LSB "
                    f"{sig.scale:g} {sig.unit}, the frame that carries it with mode = "
                    f"{cfg.mode!r} (e.g. {sig.scale:g}, {2 * sig.scale:g})",
                    where,
                )


def replace_values(cfg: Config, **changes: Any) -> Config:
    """A checked copy with top-level fields replaced (e.g. ``firmware="fixed"``)."""
    values = flatten(cfg)
    for key, value in changes.items():
        values[key] = validate_value(key, value, "")
    return _checked(values, cfg.source, "")


__all__ = [
    "Config",
    "builtin_names",
    "check_rules",
    "dataclasses",
    "from_mapping",
    "load",
    "parse_override",
    "replace_values",
    "run_duration_s",
    "trajectory_params",
    "validate_value",
    "with_faults",
    "with_overrides",
]
