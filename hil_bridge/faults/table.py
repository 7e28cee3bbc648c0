"""The ``fault`` scenario key: ``[[fault]]`` tables and ``--fault`` shorthands, validated.

A scenario schedules faults as an array of tables::

    [[fault]]
    target = "imu.yaw"      # `tasr-fil faults --list` names every target and kind
    kind = "stuck"
    start_s = 30.0
    duration_s = 5.0        # omitted: to the end of the run
    # the kind's parameters (value, std, offset, probability, file, ...)

and the command line with ``--fault TARGET:KIND@START[+DURATION][,key=value...]``
(``imu.yaw:stuck@30+5``, ``"can.babbler:babble@10,id=0"``; values are TOML values). Each
table is checked against its catalogue entry like every other scenario value: a refusal is
one line naming the table and the key (``fault[2].kind = 'melt' is not allowed: one of
...``). :func:`check_faults` adds the rules that need the rest of the scenario (inside
the run, the modes, the actuator chain, the files).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hil_bridge.errors import ScenarioError
from hil_bridge.faults.catalogue import BY_NAME, CATALOGUE, FAULTED_IDS, TARGETS, kinds_of
from hil_bridge.faults.model import FaultSpec

if TYPE_CHECKING:
    from hil_bridge.config import Config

MAX_FAULTS = 256  # tables one scenario may hold
MAX_TIME_S = 36_000.0  # [s] as every other time of a scenario
FIXED_KEYS = ("target", "kind", "start_s", "duration_s")


class FaultTables:
    """The declared shape of the ``fault`` key: a list of fault tables (a config shape)."""

    def describe(self) -> str:
        """What is allowed, in words (``tasr-fil params`` prints it)."""
        names = ", ".join(e.name for e in CATALOGUE)
        return (
            f"a list of up to {MAX_FAULTS} [[fault]] tables {{target, kind, start_s [s], "
            "duration_s [s] (omitted: to the end), the kind's parameters}} with target:kind "
            f"one of {names} (parameters, units and reactions: `tasr-fil faults --list`)"
        )

    def convert(self, value: object) -> tuple[FaultSpec, ...]:
        """The tables as fault records; raises :class:`ScenarioError` naming table and key."""
        if not isinstance(value, list | tuple):
            raise ScenarioError("fault", value, "a list of [[fault]] tables")
        if len(value) > MAX_FAULTS:
            raise ScenarioError("fault", f"({len(value)} tables)", f"at most {MAX_FAULTS}")
        return tuple(spec_from_table(t, i) for i, t in enumerate(value))


def spec_from_table(table: object, index: int, origin: str = "") -> FaultSpec:
    """One validated fault from a ``[[fault]]`` table (or a record given back)."""
    where = f"fault[{index}]"
    if isinstance(table, FaultSpec):
        origin = origin or table.origin
        table = table.as_table()
    if not isinstance(table, Mapping):
        raise ScenarioError(where, table, "a table {target, kind, start_s, ...}")
    origin = origin or where
    target = table.get("target")
    if target not in TARGETS:
        raise ScenarioError(f"{where}.target", target, "one of " + ", ".join(map(repr, TARGETS)))
    assert isinstance(target, str)
    kind = table.get("kind")
    kinds = kinds_of(target)
    if kind not in kinds:
        raise ScenarioError(
            f"{where}.kind", kind, f"one of {', '.join(map(repr, kinds))} for {target}"
        )
    entry = BY_NAME[f"{target}:{kind}"]
    allowed_keys = (*FIXED_KEYS, *(p.name for p in entry.params))
    for key in table:
        if key not in allowed_keys:
            raise ScenarioError(
                f"{where}.{key}", table[key], f"a key of {entry.name}: {', '.join(allowed_keys)}"
            )
    start = _time(table.get("start_s"), f"{where}.start_s", positive=False)
    duration: float | None = None
    if "duration_s" in table:
        if entry.duration == "forbidden":
            raise ScenarioError(
                f"{where}.duration_s",
                table["duration_s"],
                f"omitted: {entry.name} is an event at start_s",
            )
        duration = _time(table["duration_s"], f"{where}.duration_s", positive=True)
    params: list[tuple[str, Any]] = []
    for p in entry.params:
        if p.name not in table:
            if p.default is None:
                raise ScenarioError(f"{where}.{p.name}", "(missing)", f"{p.allowed()} (required)")
            params.append((p.name, p.default))
            continue
        try:
            params.append((p.name, p.check(table[p.name])))
        except ValueError as exc:
            raise ScenarioError(f"{where}.{p.name}", table[p.name], str(exc)) from exc
    return FaultSpec(entry.target, entry.kind, start, duration, tuple(params), origin)


def _time(value: object, key: str, *, positive: bool) -> float:
    ok = (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and (value > 0 if positive else value >= 0)
        and value <= MAX_TIME_S
    )
    if not ok:
        lo = "> 0" if positive else ">= 0"
        raise ScenarioError(key, "(missing)" if value is None else value, f"a number {lo} and "
                            f"<= {MAX_TIME_S:g} [s]")  # fmt: skip
    return float(value)  # type: ignore[arg-type]


# --- the --fault shorthand ---------------------------------------------------------------------

SHORTHAND = "TARGET:KIND@START[+DURATION][,key=value...]"


def _split_top(text: str) -> list[str]:
    """``text`` split at the commas outside brackets and quotes."""
    parts: list[str] = []
    cur: list[str] = []
    depth, quote = 0, ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    return parts


def _toml_value(raw: str) -> Any:
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        return raw  # a bare word: a string such as value=nan or a file path


def parse_shorthand(text: str) -> dict[str, Any]:
    """The ``[[fault]]`` table a ``--fault`` shorthand stands for (validated later).

    ``imu.yaw:stuck@30+5`` → {target "imu.yaw", kind "stuck", start_s 30, duration_s 5};
    parameters follow as ``,key=value`` (TOML values: ``,offset=[1, 0]``, ``,id=0x10``).
    """
    head, *rest = _split_top(text.strip())
    name, at, when = head.partition("@")
    target, colon, kind = name.partition(":")
    if not (at and colon and target and kind and when):
        raise ScenarioError("fault", text, f"{SHORTHAND}, e.g. imu.yaw:stuck@30+5", "--fault")
    start_text, plus, duration_text = when.partition("+")
    table: dict[str, Any] = {"target": target.strip(), "kind": kind.strip()}
    for key, raw in (("start_s", start_text), ("duration_s", duration_text if plus else None)):
        if raw is None:
            continue
        value = _toml_value(raw.strip())
        if isinstance(value, str):
            raise ScenarioError("fault", text, f"{SHORTHAND}: {key} a number of seconds", "--fault")
        table[key] = value
    entry = BY_NAME.get(f"{table['target']}:{table['kind']}")
    strings = {p.name for p in entry.params if p.kind is str} if entry is not None else set()
    for item in rest:
        key, eq, raw = item.partition("=")
        key, raw = key.strip(), raw.strip()
        if not eq or not key:
            raise ScenarioError("fault", text, f"{SHORTHAND}: parameters as key=value", "--fault")
        value = _toml_value(raw)
        if key in strings and not isinstance(value, str):
            value = raw  # a string parameter: the text as written (value=inf, file=2024.tlog)
        table[key] = value.strip() if isinstance(value, str) else value
    return table


# --- the rules that need the rest of the scenario -------------------------------------------------


def alias_specs(cfg: Config) -> list[FaultSpec]:
    """The catalogue faults the ``faults.*`` keys stand for (their first, compact form)."""
    f = cfg.faults
    out: list[FaultSpec] = []
    ids = FAULTED_IDS
    if f.can_drop_probability > 0.0:
        out.append(FaultSpec("can.bus", "drop", 0.0, None,
                             (("probability", f.can_drop_probability), ("ids", ids)),
                             "faults.can_drop_probability"))  # fmt: skip
    if f.can_corrupt_probability > 0.0:
        params = (("probability", f.can_corrupt_probability), ("ids", ids), ("byte", 3),
                  ("mask", 0x10))  # fmt: skip
        out.append(FaultSpec("can.bus", "corrupt", 0.0, None, params,
                             "faults.can_corrupt_probability"))  # fmt: skip
    if f.uart_outage:
        a, b = f.uart_outage
        out.append(FaultSpec("uart.jetson", "off", a, b - a, (), "faults.uart_outage"))
    if f.stop_after_s is not None:
        out.append(FaultSpec("sim.run", "abort", f.stop_after_s, None, (), "faults.stop_after_s"))
    return out


def check_faults(cfg: Config, duration_s: float, where: str = "") -> None:
    """The rules of the ``fault`` key that span keys; raises :class:`ScenarioError`."""
    for i, spec in enumerate(cfg.fault):
        entry = BY_NAME[spec.name]
        key = f"fault[{i}]"
        if spec.start_s >= duration_s:
            raise ScenarioError(
                f"{key}.start_s",
                spec.start_s,
                f"a time before the end of the run (duration_s = {duration_s:g} s)",
                where,
            )
        if cfg.mode not in entry.modes:
            raise ScenarioError(
                f"{key}.target",
                spec.target,
                f"a fault modelled with mode = {cfg.mode!r}: {entry.name} is "
                f"{' and '.join(entry.modes)} only (use mode = {entry.modes[0]!r})",
                where,
            )
        for name, needed in entry.requires:
            if getattr(cfg, name) != needed:
                raise ScenarioError(
                    f"{key}.target",
                    spec.target,
                    f"a fault of this rig: {entry.name} needs {name} = {needed!r}",
                    where,
                )
        for pname, value in spec.params:
            if pname == "file" and not Path(str(value)).is_file():
                raise ScenarioError(f"{key}.file", value, "an existing file", where)


__all__ = [
    "SHORTHAND",
    "FaultTables",
    "alias_specs",
    "check_faults",
    "parse_shorthand",
    "spec_from_table",
]
