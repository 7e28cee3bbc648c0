"""A run's config as a document and a hash, and a run's summary as one table row.

The row of a run (docs/campaigns.md) holds: ``row`` (its index in the design),
``config_hash`` (SHA-256 of ``config_json``), ``config_json`` (the full config and its
source, from which ``rerun`` rebuilds it), ``status`` (``ok``; ``error``: the run raised;
``lost``: the engine could not finish it), ``error``, ``worker``, ``wall_s`` (the run's own
wall time, machine-dependent), ``axis.<key>`` (every varied key), ``passed`` and
``pass.<criterion>``, ``summary_json`` (summary.json's text, byte for byte) and every key of
summary.json flattened with dots (``rms_settled.z``, ``timing.violations.deadline``,
``parameters.beta``). NaN is null, as in summary.json; a list is its JSON text.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from typing import Any

from hil_bridge import config
from hil_bridge.config import Config
from hil_bridge.errors import CampaignError

META_COLUMNS = (
    "row",
    "config_hash",
    "status",
    "error",
    "worker",
    "wall_s",
    "passed",
    "config_json",
    "summary_json",
)
AXIS_PREFIX = "axis."
PASS_PREFIX = "pass."
STATUSES = ("ok", "error", "lost")


def _jsonable(value: Any) -> Any:
    as_table = getattr(value, "as_table", None)
    if callable(as_table):  # a value that knows the table a scenario file writes (a fault)
        return _jsonable(as_table())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _jsonable(dataclasses.asdict(value))
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def config_json(cfg: Config) -> str:
    """The config as canonical JSON: ``{"config": {dotted key: value}, "source": ...}``."""
    doc = {"config": _jsonable(cfg.to_dict()), "source": cfg.source}
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)


def config_hash(text: str) -> str:
    """The content hash of a config document (hex SHA-256)."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def config_from_json(text: str) -> Config:
    """Rebuild the config of a row from its ``config_json`` (checked as a scenario)."""
    try:
        doc = json.loads(text)
        values = {k: v for k, v in doc["config"].items() if v is not None}
        source = str(doc["source"])
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise CampaignError(f"a row's config_json is not a config document: {exc}") from exc
    cfg = config.from_mapping(values, source)
    if config_json(cfg) != text:
        raise CampaignError("a row's config_json does not rebuild the same config")
    return cfg


def cell(value: Any) -> Any:
    """A value as stored in the table: NaN as null, a list or table as its JSON text."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list | tuple | Mapping):
        return json.dumps(_jsonable(value), sort_keys=True)
    return value


def flatten_summary(summary: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """summary.json's keys with dots; an empty table leaves no column."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_summary(value, dotted + "."))
        else:
            out[dotted] = cell(value)
    return out


def metric_columns(row: Mapping[str, Any]) -> dict[str, Any]:
    """The summary keys of a table row (the meta, axis and pass columns left out)."""
    return {
        k: v
        for k, v in row.items()
        if k not in META_COLUMNS and not k.startswith((AXIS_PREFIX, PASS_PREFIX))
    }
