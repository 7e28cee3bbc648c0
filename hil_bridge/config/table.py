"""The parameter table, derived from the section dataclasses (one source of truth).

Walking :class:`~hil_bridge.config.sections.Config` field by field gives every declared
parameter with its dotted key; :func:`flatten` and :func:`build` convert between a typed
config and the flat ``{dotted key: value}`` mapping that scenario files, ``--set``,
``summary.json``'s ``parameters`` and a recording's metadata use.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from typing import Any

from hil_bridge.config.fields import Param, ParamValue
from hil_bridge.config.sections import Config


def _walk(
    cls: type, prefix: str = ""
) -> Iterator[tuple[str, dataclasses.Field[Any], Param | None]]:
    for f in dataclasses.fields(cls):
        if f.metadata.get("section"):
            yield from _walk(f.default_factory, f"{prefix}{f.name}.")  # type: ignore[arg-type]
        elif "param" in f.metadata:
            yield f"{prefix}{f.name}", f, f.metadata["param"]


PARAMS: tuple[Param, ...] = tuple(
    dataclasses.replace(p, key=key) for key, _f, p in _walk(Config) if p is not None
)
PARAMS_BY_KEY: dict[str, Param] = {p.key: p for p in PARAMS}


def flatten(cfg: Any, prefix: str = "") -> dict[str, ParamValue | None]:
    """The flat ``{dotted key: value}`` mapping of a config (every declared key)."""
    out: dict[str, ParamValue | None] = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if f.metadata.get("section"):
            out.update(flatten(value, f"{prefix}{f.name}."))
        elif "param" in f.metadata:
            out[f"{prefix}{f.name}"] = value
    return out


def build(values: Mapping[str, Any], source: str) -> Config:
    """A config from a complete flat mapping of checked values (no validation here)."""

    def make(cls: type, prefix: str) -> Any:
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.metadata.get("section"):
                kwargs[f.name] = make(f.default_factory, f"{prefix}{f.name}.")  # type: ignore[arg-type]
            elif "param" in f.metadata:
                kwargs[f.name] = values[f"{prefix}{f.name}"]
        return cls(**kwargs)

    cfg: Config = make(Config, "")
    return dataclasses.replace(cfg, source=source)


def defaults() -> dict[str, ParamValue | None]:
    """Every declared key with its default."""
    return {p.key: p.default for p in PARAMS}
