"""Scenario files: TOML, validated against the declared parameters of :mod:`hil_bridge.params`.

A scenario is a flat mapping of dotted keys to values; TOML tables nest the keys
(``[plant] substep_us = 1000`` is ``plant.substep_us``). Built-in scenarios ship with the
package and run by name (``spiral``, ``raster``); any other argument is a file path.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from hil_bridge.errors import ScenarioError
from hil_bridge.params import PARAMS, PARAMS_BY_KEY, Param, ParamValue


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    root = resources.files("hil_bridge") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and dotted not in PARAMS_BY_KEY:
            flat.update(_flatten(value, dotted + "."))
        else:
            flat[dotted] = value
    return flat


def _unknown(key: str, where: str) -> ScenarioError:
    close = difflib.get_close_matches(key, PARAMS_BY_KEY, n=3)
    hint = f"did you mean {', '.join(close)}?" if close else "see `tasr-fil params`"
    return ScenarioError(key, "(unknown key)", f"a declared parameter; {hint}", where)


def _check_number(p: Param, value: float, where: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(p.key, value, p.allowed(), where)
    if (p.minimum is not None and value < p.minimum) or (
        p.maximum is not None and value > p.maximum
    ):
        raise ScenarioError(p.key, value, p.allowed(), where)


def validate_value(p: Param, value: Any, where: str = "") -> ParamValue:
    """Check one value against its declaration; return it in its declared type."""
    if p.kind is bool:
        if not isinstance(value, bool):
            raise ScenarioError(p.key, value, p.allowed(), where)
        return value
    if p.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(p.key, value, p.allowed(), where)
        _check_number(p, value, where)
        return value
    if p.kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(p.key, value, p.allowed(), where)
        _check_number(p, float(value), where)
        return float(value)
    if p.kind is str:
        if not isinstance(value, str) or (p.choices and value not in p.choices):
            raise ScenarioError(p.key, value, p.allowed(), where)
        return value
    if not isinstance(value, list):
        raise ScenarioError(p.key, value, p.allowed(), where)
    return value


def parse_override(text: str) -> tuple[str, ParamValue]:
    """Parse one ``--set key=value`` (the value is read as a TOML value, else as a string)."""
    if "=" not in text:
        raise ScenarioError(text, "(no '=')", "key=value, e.g. beta=5", "--set")
    key, raw = (part.strip() for part in text.split("=", 1))
    if key not in PARAMS_BY_KEY:
        raise _unknown(key, "--set")
    p = PARAMS_BY_KEY[key]
    try:
        value: Any = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word: a string choice such as controller=bsc
    if p.kind is str and not isinstance(value, str):
        value = raw
    return key, validate_value(p, value, "--set")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: every declared key has a value (None where derived later)."""

    values: Mapping[str, ParamValue | None]
    source: str  # where it came from: a built-in name or a path

    def __getitem__(self, key: str) -> Any:
        if key not in PARAMS_BY_KEY:
            raise KeyError(key)
        return self.values[key]

    def explicit(self) -> dict[str, ParamValue]:
        """Values that differ from the declared defaults."""
        return {
            k: v for k, v in self.values.items() if v is not None and v != PARAMS_BY_KEY[k].default
        }

    def with_overrides(self, overrides: Iterable[str]) -> Scenario:
        """A copy with ``--set key=value`` overrides applied (validated)."""
        values = dict(self.values)
        for text in overrides:
            key, value = parse_override(text)
            values[key] = value
        return Scenario(values, self.source)

    def to_dict(self) -> dict[str, ParamValue | None]:
        """Plain mapping (for summary.json)."""
        return dict(self.values)


def from_mapping(table: Mapping[str, Any], source: str) -> Scenario:
    """Validate a parsed TOML table."""
    flat = _flatten(table)
    values: dict[str, ParamValue | None] = {p.key: p.default for p in PARAMS}
    for key, value in flat.items():
        if key not in PARAMS_BY_KEY:
            raise _unknown(key, source)
        values[key] = validate_value(PARAMS_BY_KEY[key], value, source)
    return Scenario(values, source)


def load(name_or_path: str) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path."""
    path = Path(name_or_path)
    if name_or_path in builtin_names() and not path.exists():
        res = resources.files("hil_bridge") / "scenarios" / f"{name_or_path}.toml"
        text = res.read_text(encoding="utf-8")
        source = name_or_path
    else:
        if not path.is_file():
            raise ScenarioError(
                "scenario",
                name_or_path,
                f"a built-in name ({', '.join(builtin_names())}) or an existing .toml file",
            )
        text = path.read_text(encoding="utf-8")
        source = str(path)
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("scenario", source, f"valid TOML ({exc})") from exc
    return from_mapping(table, source)
