"""The catalogue axis: the fault catalogue as one axis of a campaign, judged as the matrix is.

::

    [[axis]]
    key = "fault"
    catalogue = "*"          # the entries whose target:kind match the glob (or a list of globs)
    start_s = [10.0, 25.0]   # [s] when each fault starts: a second axis, fault.start_s

The entries are read from the catalogue (:data:`hil_bridge.faults.catalogue.CATALOGUE`) when
the campaign is loaded, so an entry added to the catalogue is in the sweep without anyone
editing a list. A row injects its entry as ``tasr-fil faults`` does
(:func:`hil_bridge.faults.matrix.fault_values`): one ``fault`` table from ``fault.start_s``
for the entry's test window, on the rig the entry requires (``actuators = "full"`` for the
jets and servos), a replay fault replaying the campaign's baseline — the fault-free base run,
recorded into ``DIR/baseline/`` before the first row. The table holds the entry's name in
``axis.fault`` and the start in ``axis.fault.start_s``.

The axis brings the criterion ``as_documented``: the matrix's judgement
(:func:`hil_bridge.faults.matrix.as_documented`) of the row — the fault's record in
summary.json says the firmware reacted as the entry documents (state, check, latency), or,
for the emulator's own crash rehearsal, the run stopped at the fault. It reads the table
row alone (the entry, the fault's record, the error), not the run.

``tasr-fil faults`` keeps its own process pool: its rows need the run's time series (the
worst error after the fault, the recovery), which a campaign row does not carry.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil_bridge.errors import RunAborted, ScenarioError
from hil_bridge.faults.catalogue import BY_NAME

FAULT_KEY = "fault"  # the axis's key: the scenario key it sets
START_KEY = "fault.start_s"  # the second axis: when the fault starts [s]
KIND = "catalogue"
CRITERION = "as_documented"
TABLE_KEYS = ("key", KIND, "start_s")
BASELINE_DIR = "baseline"  # DIR/baseline/: the recordings the replay faults replay
RECORDING_NAMES = {"tlog": "run.tlog", "log": "run.log"}
MAX_START_S = 36_000.0  # [s] as every other time of a scenario
ABORTED = RunAborted.__name__  # a row's error begins with the class of what the run raised
ORIGIN = "fault[0]"  # the record of the axis's fault: the row's only fault table


def entry_names(raw: object, where: str) -> tuple[str, ...]:
    """The catalogue entries the globs ``raw`` (a string or a list of them) match, in the
    catalogue's order; a glob that matches none is refused."""
    from hil_bridge.faults import matrix  # noqa: PLC0415  # loaded only when a file has the axis

    globs = [raw] if isinstance(raw, str) else raw
    if not isinstance(globs, list) or not globs or not all(isinstance(g, str) for g in globs):
        raise ScenarioError(
            f"axis.{KIND}", raw, "a glob over target:kind ('*': every entry) or a list of them",
            where,
        )  # fmt: skip
    chosen = {e.name for g in globs for e in matrix.select(g, f"axis.{KIND}", where)}
    return tuple(e.name for e in matrix.select(None) if e.name in chosen)


def start_times(raw: object, where: str) -> tuple[float, ...]:
    """The distinct start times [s] of ``start_s = [...]``."""
    allowed = f"a non-empty list of distinct times in [0, {MAX_START_S:g}] s"
    if (
        not isinstance(raw, list)
        or not raw
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in raw)
        or not all(math.isfinite(v) and 0.0 <= v <= MAX_START_S for v in raw)
        or len(set(raw)) != len(raw)
    ):
        raise ScenarioError("axis.start_s", raw, allowed, where)
    return tuple(float(v) for v in raw)


def recordings_needed(names: tuple[str, ...]) -> set[str]:
    """The baseline recordings (``tlog``, ``log``) the entries ``names`` replay."""
    from hil_bridge.faults import matrix  # noqa: PLC0415

    return {need for n in names if (need := matrix.recording_needed(BY_NAME[n])) is not None}


def baseline_paths(out: Path) -> dict[str, Path]:
    """Where a campaign in ``out`` keeps its baseline's recordings (absolute: rows name them)."""
    folder = out.resolve() / BASELINE_DIR
    return {what: folder / name for what, name in RECORDING_NAMES.items()}


def config_values(
    values: Mapping[str, Any], recordings: Mapping[str, Path] | None, where: str
) -> dict[str, Any]:
    """A row's scenario values: its entry and start replaced by the matrix's fault values."""
    from hil_bridge.faults import matrix  # noqa: PLC0415

    entry = BY_NAME[str(values[FAULT_KEY])]
    need = matrix.recording_needed(entry)
    if need is not None and (recordings is None or need not in recordings):
        raise ScenarioError(
            FAULT_KEY, entry.name,
            "a fault with a baseline recording to replay: the campaign command records one "
            f"into DIR/{BASELINE_DIR}/ before the first row", where,
        )  # fmt: skip
    out = {k: v for k, v in values.items() if k not in (FAULT_KEY, START_KEY)}
    out.update(matrix.fault_values(entry, float(values[START_KEY]), recordings or {}))
    return out


def fault_record(row: Mapping[str, Any]) -> dict[str, Any] | None:
    """The row's record of the axis's fault (summary.json's ``faults``), or None."""
    text = row.get("faults")
    if not isinstance(text, str):
        return None
    try:
        records = json.loads(text)
    except ValueError:
        return None
    if not isinstance(records, list):
        return None
    found = [r for r in records if isinstance(r, dict) and r.get("origin") == ORIGIN]
    return found[0] if found else None


def aborted(row: Mapping[str, Any]) -> bool:
    """The row's run stopped on purpose (its error is a RunAborted)."""
    error = row.get("error")
    return row.get("status") == "error" and str(error or "").split(":", 1)[0] == ABORTED


@dataclass(frozen=True, slots=True)
class Reaction:
    """The criterion a catalogue axis brings: the row reacted as its entry documents."""

    name: str = CRITERION
    text: str = "the firmware reacts as the fault's catalogue entry documents (`tasr-fil faults`)"
    keys: tuple[str, ...] = ()
    judges_errors: bool = True  # a run that stopped is judged too (the crash rehearsal)

    def evaluate(self, row: Mapping[str, Any]) -> bool | None:
        """True or False by the matrix's rule; None for a lost row or a row of no entry."""
        from hil_bridge.faults import matrix  # noqa: PLC0415

        entry = BY_NAME.get(str(row.get(f"axis.{FAULT_KEY}")))
        if entry is None or row.get("status") not in ("ok", "error"):
            return None
        record = fault_record(row)
        verdict = None if record is None else record.get("as_expected")
        return matrix.as_documented(entry, verdict if isinstance(verdict, bool) else None,
                                    aborted(row))  # fmt: skip


def observed(row: Mapping[str, Any]) -> str:
    """What the firmware did in one row, in a few words (the report's failing cells)."""
    if aborted(row):
        return f"stopped ({ABORTED})"
    if row.get("status") != "ok":
        return f"{row.get('status')}: {row.get('error')}"
    record = fault_record(row)
    if record is None:
        return "no fault record"
    state = record.get("state_after") or "?"
    if not record.get("detected"):
        return f"{state}, not detected"
    latency = record.get("detect_latency_s")
    after = f" in {latency:.3f} s" if isinstance(latency, int | float) else ""
    return f"{state}, {record.get('detected_by')}{after}"


def documented(name: str) -> str:
    """The entry's documented reaction in a few words: the state and the expected check."""
    r = BY_NAME[name].reaction
    if not r.checks:
        return f"{r.state}, not detectable"
    how = "may be " if r.optional else ""
    within = f" ≤ {r.within_s:g} s" if r.within_s is not None else ""
    return f"{r.state}, {how}{'/'.join(r.checks)}{within}"


__all__ = [
    "BASELINE_DIR",
    "CRITERION",
    "FAULT_KEY",
    "KIND",
    "START_KEY",
    "Reaction",
    "baseline_paths",
    "config_values",
    "documented",
    "entry_names",
    "fault_record",
    "observed",
    "recordings_needed",
    "start_times",
]
