"""The fault matrix: every catalogue entry injected into one scenario, one run each.

:func:`jobs` turns a scenario and a pattern into one :class:`MatrixJob` per matching entry
(the fault at ``start_s`` for the entry's test window, the rig it needs, the baseline's
recordings for the replay faults); :func:`map_runs` runs them on every core; the run of one
job (:func:`hil_bridge.commands.faults.run_job`, which uses the lockstep mode) gives one
:class:`MatrixRow`; :func:`write` writes matrix.json, matrix.md and matrix.png.

``map_runs`` is the one place that decides where runs execute: a process pool with the
spawn start method, one worker per core. The campaigns' catalogue axis
(:mod:`hil_bridge.campaign.fault_axis`) injects an entry with :func:`fault_values` and
judges its run with :func:`as_documented`, so a campaign and the matrix agree.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import fnmatch
import json
import multiprocessing as mp
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from hil_bridge.errors import ScenarioError
from hil_bridge.faults.catalogue import CATALOGUE
from hil_bridge.faults.model import Entry

if TYPE_CHECKING:
    from hil_bridge.config import Config

J = TypeVar("J")
R = TypeVar("R")
RECOVERED_FLOOR_M = 0.05  # [m] a final error this small is tracking, whatever the baseline's
RECOVERED_FACTOR = 2.0  # a final error within this multiple of the baseline's is recovered
FINAL_WINDOW_S = 1.0  # [s] the end of the run judged for recovery
RUN_ABORT = "node_injectors.RunAbort"  # the injector of the emulator's own crash rehearsal


@dataclass(frozen=True, slots=True)
class MatrixJob:
    """One entry on the scenario: the config with the fault in it, and what to judge by."""

    entry: str  # target:kind
    cfg: Config
    start_s: float  # [s]
    end_s: float | None  # [s] None: to the end of the run
    baseline_final_m: float  # [m] the fault-free run's position error over its last second


@dataclass
class MatrixRow:
    """What one entry did (a row of matrix.json)."""

    entry: str
    target: str
    kind: str
    start_s: float
    end_s: float | None
    expected: str
    detected: bool = False
    detected_by: str | None = None
    detect_latency_s: float | None = None
    state_after: str = ""
    final_state: str = ""
    worst_error_m: float | None = None  # [m] largest |(x_e, y_e, z_e)| after start_s
    recovered: bool | None = None  # None: the fault lasts to the end of the run
    as_expected: bool = False
    error: str = ""  # the run failed: what it raised


def select(pattern: str | None, key: str = "--only", where: str = "") -> list[Entry]:
    """The entries whose ``target:kind`` matches the glob ``pattern`` (None: all); a refusal
    names ``key`` (and ``where``)."""
    if pattern is None:
        return list(CATALOGUE)
    chosen = [e for e in CATALOGUE if fnmatch.fnmatchcase(e.name, pattern)]
    if not chosen:
        raise ScenarioError(
            key, pattern, "a glob matching a catalogue entry, e.g. 'imu.yaw:*' "
            "(`tasr-fil faults --list`)", where
        )  # fmt: skip
    return chosen


def recording_needed(entry: Entry) -> str | None:
    """Which baseline recording a replay entry replays (``tlog`` or ``log``), else None."""
    if not any(p.name == "file" for p in entry.params):
        return None
    return "tlog" if entry.target.startswith("uart") else "log"


def fault_values(entry: Entry, start_s: float, recordings: Mapping[str, Path]) -> dict[str, Any]:
    """The scenario values that inject ``entry`` from ``start_s`` for its test window: the
    rig it requires (e.g. actuators = full) and its ``fault`` table, a replay fault's file
    being the baseline's recording (``recordings``: ``tlog``, ``log``)."""
    table: dict[str, Any] = {"target": entry.target, "kind": entry.kind, "start_s": start_s}
    if entry.duration != "forbidden" and entry.test_duration_s is not None:
        table["duration_s"] = entry.test_duration_s
    needed = recording_needed(entry)
    if needed is not None:
        table["file"] = str(recordings[needed])
    return {**dict(entry.requires), "fault": [table]}


def as_documented(entry: Entry, record_as_expected: bool | None, aborted: bool) -> bool:
    """Whether one run of ``entry`` reacted as its catalogue entry documents: a run stopped
    on purpose (``RunAborted``) only for the entry that rehearses that stop; otherwise the
    verdict of the fault's record in summary.json (:mod:`hil_bridge.faults.records`)."""
    if aborted:
        return entry.injector == RUN_ABORT
    return record_as_expected is True


def jobs(
    base: Config,
    entries: Iterable[Entry],
    start_s: float,
    baseline_final_m: float,
    recordings: dict[str, Path],
) -> list[MatrixJob]:
    """One job per entry: ``base`` with the entry's fault from ``start_s`` for its test
    window, the rig it requires (e.g. actuators = full), and for a replay fault the
    baseline's ``recordings`` (``tlog``, ``log``) as its file."""
    from hil_bridge.config import loader  # noqa: PLC0415  # the config imports this package

    out = []
    for e in entries:
        values = fault_values(e, start_s, recordings)
        cfg = loader.replace_values(base, **values)
        end = values["fault"][0].get("duration_s")
        out.append(
            MatrixJob(
                e.name, cfg, start_s, None if end is None else start_s + end, baseline_final_m
            )
        )
    return out


def map_runs(fn: Callable[[J], R], items: Sequence[J], workers: int | None = None) -> list[R]:
    """``[fn(item) for item in items]`` on ``workers`` processes (default: every core), in
    order. ``fn`` and the items must pickle (spawned workers import ``fn``'s module)."""
    n = max(1, min(workers or os.cpu_count() or 1, len(items)))
    if n == 1:
        return [fn(item) for item in items]
    ctx = mp.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=n, mp_context=ctx) as pool:
        return list(pool.map(fn, items))


# --- outputs ----------------------------------------------------------------------------------


def matrix_json(meta: dict[str, Any], rows: Sequence[MatrixRow]) -> str:
    """matrix.json: the run's facts and one object per entry."""
    doc = {**meta, "entries": [dataclasses.asdict(r) for r in rows]}
    return json.dumps(doc, indent=2, sort_keys=True, ensure_ascii=False) + "\n"


def _num(v: float | None, fmt: str = ".3f") -> str:
    return "—" if v is None else format(v, fmt)


def matrix_markdown(meta: dict[str, Any], rows: Sequence[MatrixRow]) -> str:
    """matrix.md: one table row per entry."""
    ok = sum(r.as_expected for r in rows)
    lines = [
        f"# Fault matrix: {meta['scenario']}",
        "",
        f"{len(rows)} entries, each injected at t = {meta['start_s']:g} s into a "
        f"{meta['duration_s']:g} s lockstep run (seed {meta['seed']}); {ok} reacted as "
        f"documented. Baseline position error over the last second: "
        f"{meta['baseline_final_m']:.4f} m.",
        "",
        "| entry | detected by | latency [s] | state after | worst error [m] | recovered | "
        "as documented | documented reaction |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rec = "—" if r.recovered is None else ("yes" if r.recovered else "no")
        verdict = "yes" if r.as_expected else ("**no** " + (f"({r.error})" if r.error else ""))
        lines.append(
            f"| `{r.entry}` | {r.detected_by or '—'} | {_num(r.detect_latency_s)} | "
            f"{r.state_after or '—'} | {_num(r.worst_error_m)} | {rec} | {verdict.strip()} | "
            f"{r.expected.replace('|', '/')} |"
        )
    return "\n".join(lines) + "\n"


def matrix_figure(path: Path, rows: Sequence[MatrixRow], bound_s: float) -> Path:
    """matrix.png: detection latency and worst position error per entry, green where the
    reaction is the documented one."""
    import matplotlib  # noqa: PLC0415  # figures only when written

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    n = len(rows)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 0.28 * n + 1.6), sharey=True)
    ys = list(range(n))
    colors = ["tab:green" if r.as_expected else "tab:red" for r in rows]
    lat = [r.detect_latency_s if r.detect_latency_s is not None else 0.0 for r in rows]
    ax1.barh(ys, lat, color=colors)
    ax1.axvline(bound_s, color="k", ls="--", lw=0.8, label=f"{bound_s:g} s bound")
    ax1.set_xlabel("detection latency [s] (0: not detected)")
    ax1.legend(loc="lower right", fontsize=8)
    err = [max(r.worst_error_m or 0.0, 1e-4) for r in rows]
    ax2.barh(ys, err, color=colors)
    ax2.set_xscale("log")
    ax2.set_xlabel("worst position error after the fault [m]")
    ax1.set_yticks(ys, [r.entry for r in rows], fontsize=7)
    ax1.invert_yaxis()
    fig.suptitle("fault matrix: green = the documented reaction, red = not")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write(out: Path, meta: dict[str, Any], rows: Sequence[MatrixRow], bound_s: float) -> list[Path]:
    """matrix.json, matrix.md and matrix.png into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "matrix.json", out / "matrix.md"]
    paths[0].write_text(matrix_json(meta, rows), encoding="utf-8")
    paths[1].write_text(matrix_markdown(meta, rows), encoding="utf-8")
    paths.append(matrix_figure(out / "matrix.png", rows, bound_s))
    return paths


__all__ = [
    "MatrixJob",
    "MatrixRow",
    "as_documented",
    "fault_values",
    "jobs",
    "map_runs",
    "matrix_json",
    "matrix_markdown",
    "recording_needed",
    "select",
    "write",
]
