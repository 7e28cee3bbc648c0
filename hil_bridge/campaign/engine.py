"""The campaign engine: rows as Dask tasks, results into the table as they finish.

The engine knows no mode: it is handed the task function (a config → the run's outcome,
:mod:`hil_bridge.commands.campaign_task`) and the recording function, both importable by
module path on every worker. It submits every row the table does not hold yet (by config
hash), and as each task finishes it evaluates the criteria, appends the row to the table
and, where ``[keep]`` asks, submits a second task that runs the row again with its
recording and figures (runs are deterministic) and writes the files under ``DIR/runs/``.

Faults of the engine itself: a worker that dies mid-task has its task run again on
another worker by the Dask scheduler (the row arrives once: the client writes each task's
result once); a task whose workers die too often (the scheduler's ``allowed-failures``) is
a ``lost`` row, run again on the next resume; a run that raises is an ``error`` row. An
interrupt (Ctrl-C, SIGTERM) flushes every finished row before it goes on up.
"""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from distributed import Client, Future, as_completed

from hil_bridge.campaign import rows, table
from hil_bridge.campaign.design import Design, DesignRow
from hil_bridge.campaign.progress import ProgressBar, outcome
from hil_bridge.config import Config
from hil_bridge.errors import CampaignError

# → {"status", "error", "summary_json", "wall_s", "worker"}
TaskFn = Callable[[Config], dict[str, Any]]
RecordFn = Callable[[Config, bool, bool], dict[str, bytes]]  # (cfg, recording, figures) → files
POLL_S = 0.05  # [s] between looks at the finished tasks while none is ready
RUNS_DIR = "runs"  # DIR/runs/row-NNNNNN/: the kept recordings and figures
LOST = ("KilledWorker", "CancelledError", "FutureCancelledError")


@dataclass
class Outcome:
    """What a campaign did: the table's rows of its design and the counts of this session."""

    rows: list[dict[str, Any]]
    ran: int = 0
    skipped: int = 0
    counts: dict[str, int] = field(default_factory=dict)  # passed, failed, error, lost
    kept: list[Path] = field(default_factory=list)  # folders of kept recordings/figures
    mismatched: list[int] = field(default_factory=list)  # rows whose second run differed
    wall_s: float = 0.0  # [s] from the first submission to the last row


def row_dir(out: Path, index: int) -> Path:
    """Where the kept files of design row ``index`` go."""
    return out / RUNS_DIR / f"row-{index:06d}"


def evaluate(design: Design, row: Mapping[str, Any]) -> dict[str, Any]:
    """``passed`` and ``pass.<name>`` of one table row (None: unknown).

    A run that raised has no summary: its criteria are unknown and it did not pass, unless
    every criterion judges such a run (the catalogue axis's ``as_documented``: the crash
    rehearsal's documented reaction is the stop) and holds.
    """
    ok = row.get("status") == "ok"
    verdicts = {
        c.name: c.evaluate(row) if ok or c.judges_errors else None for c in design.spec.criteria
    }
    cols: dict[str, Any] = {f"{rows.PASS_PREFIX}{n}": v for n, v in verdicts.items()}
    every = all(v is True for v in verdicts.values())
    cols["passed"] = every if ok else (True if every and verdicts else None)
    return cols


def make_row(
    design: Design, r: DesignRow, result: Mapping[str, Any], worker: str | None
) -> dict[str, Any]:
    """The table row of one finished (or failed) task."""
    text = result.get("summary_json")
    summary = rows.flatten_summary(json.loads(text)) if isinstance(text, str) else {}
    row: dict[str, Any] = {
        "row": r.index,
        "config_hash": r.config_hash,
        "status": result["status"],
        "error": result.get("error"),
        "worker": worker,
        "wall_s": result.get("wall_s"),
    }
    row.update({f"{rows.AXIS_PREFIX}{k}": rows.cell(v) for k, v in r.values.items()})
    row.update(evaluate(design, {**row, **summary}))
    row["config_json"] = r.config_json
    row["summary_json"] = text
    row.update(summary)
    return row


def _failed_result(exc: BaseException) -> dict[str, Any]:
    name = type(exc).__name__
    status = "lost" if name in LOST else "error"
    text = " ".join(str(exc).split())
    return {"status": status, "error": f"{name}: {text}" if text else name, "summary_json": None}


def _write_files(folder: Path, files: Mapping[str, bytes]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        if "/" in name or name.startswith("."):
            raise CampaignError(f"a kept file has a path, not a name: {name!r}")
        (folder / name).write_bytes(data)


class _Session:
    """One pass over the rows still to run (the engine's mutable state)."""

    def __init__(
        self,
        design: Design,
        *,
        client: Client,
        out: Path,
        results: table.ResultsTable,
        bar: ProgressBar,
        record: RecordFn | None,
    ) -> None:
        self.design = design
        self.client = client
        self.out = out
        self.results = results
        self.bar = bar
        self.record = record
        self.nonce = uuid.uuid4().hex[:8]
        self.runs: dict[str, DesignRow] = {}  # task key → its row
        self.pending: dict[str, Future] = {}  # type: ignore[type-arg]  # submitted, not handled
        self.recordings: dict[str, tuple[DesignRow, str | None]] = {}  # key → row, its summary
        self.kept_count = 0
        self.outcome = Outcome(rows=[])

    def submit_runs(self, todo: list[DesignRow], task: TaskFn) -> list[Future]:  # type: ignore[type-arg]
        futures = []
        for r in todo:
            key = f"tasr-run-{r.index}-{r.config_hash[:12]}-{self.nonce}"
            fut = self.client.submit(task, r.config, key=key, pure=False)
            futures.append(fut)
            self.pending[key] = fut
            self.runs[key] = r
        return futures

    def finished(self, fut: Future, ac: as_completed) -> None:  # type: ignore[type-arg]
        key = str(fut.key)
        self.pending.pop(key, None)
        if key in self.recordings:
            self._recorded(fut)
            return
        r = self.runs.pop(key)
        try:
            result = fut.result()
        except Exception as exc:  # the task itself failed or its workers died: a row all the same
            result = _failed_result(exc)
        row = make_row(self.design, r, result, result.get("worker"))
        self.results.append(row)
        self.outcome.ran += 1
        self.bar.row(row)
        if outcome(row) == "error":  # not the crash rehearsal that stopped as documented
            self.bar.note(f"row {r.index}: {row['error']}")
        want_rec, want_fig = self.design.spec.keep.wanted(row["passed"])
        if (
            self.record is not None
            and row["status"] == "ok"
            and (want_rec or want_fig)
            and self.kept_count < self.design.spec.keep.limit
        ):
            self.kept_count += 1
            rkey = f"tasr-record-{r.index}-{r.config_hash[:12]}-{self.nonce}"
            rec = self.client.submit(
                self.record, r.config, want_rec, want_fig, key=rkey, pure=False
            )
            self.recordings[rkey] = (r, row["summary_json"])
            self.pending[rkey] = rec
            ac.add(rec)

    def _recorded(self, fut: Future) -> None:  # type: ignore[type-arg]
        r, summary_text = self.recordings.pop(str(fut.key))
        try:
            files: dict[str, bytes] = fut.result()
        except Exception as exc:  # a kept recording that could not be made is only noted
            self.bar.note(f"row {r.index}: recording not kept ({type(exc).__name__}: {exc})")
            return
        folder = row_dir(self.out, r.index)
        _write_files(folder, files)
        self.outcome.kept.append(folder)
        second = files.get("summary.json")
        if second is not None and second.decode("utf-8") != summary_text:
            self.outcome.mismatched.append(r.index)
            self.bar.note(f"row {r.index}: its second run's summary.json differs from the row's")


def todo(design: Design, out: Path, fresh: bool = False) -> list[DesignRow]:
    """The rows of ``design`` the table in ``out`` does not hold yet (all with ``fresh``)."""
    if fresh:
        return list(design.rows)
    done = {r["config_hash"] for r in table.read(out) if r.get("status") in ("ok", "error")}
    return [r for r in design.rows if r.config_hash not in done]


def collect(design: Design, out: Path) -> list[dict[str, Any]]:
    """The table's rows that belong to ``design``."""
    hashes = {r.config_hash for r in design.rows}
    return [r for r in table.read(out) if r["config_hash"] in hashes]


def run(
    design: Design,
    client: Client,
    out: Path,
    task: TaskFn,
    record: RecordFn | None = None,
    *,
    fresh: bool = False,
    progress: bool = True,
    rows_to_run: list[DesignRow] | None = None,
) -> Outcome:
    """Run every row of ``design`` the table in ``out`` does not hold; return the outcome.

    ``rows_to_run`` is :func:`todo`'s answer when the caller has it already. Rows are
    flushed to the table as they finish; on any exit (an interrupt included) the rows
    finished so far are written before the exception goes on.
    """
    pending_rows = todo(design, out, fresh) if rows_to_run is None else rows_to_run
    results = table.ResultsTable(out, fresh=fresh)
    skipped = len(design.rows) - len(pending_rows)
    bar = ProgressBar(len(pending_rows), skipped, enabled=progress)
    session = _Session(design, client=client, out=out, results=results, bar=bar, record=record)
    session.outcome.skipped = skipped
    t0 = time.perf_counter()
    try:
        ac = as_completed(session.submit_runs(pending_rows, task), loop=client.loop)
        while not ac.is_empty():
            batch = ac.next_batch(block=False)
            if not batch:
                results.flush_if_due()
                time.sleep(POLL_S)
                continue
            for fut in batch:
                session.finished(fut, ac)
        session.outcome.wall_s = time.perf_counter() - t0
        results.compact()
    finally:
        results.flush()
        bar.close()
        if session.pending:
            client.cancel(list(session.pending.values()), force=True)
    session.outcome.rows = collect(design, out)
    session.outcome.counts = dict(bar.counts)
    return session.outcome


def tally(rows_: list[dict[str, Any]]) -> dict[str, int]:
    """Rows by outcome: passed, failed, error, lost."""
    counts = {"passed": 0, "failed": 0, "error": 0, "lost": 0}
    for r in rows_:
        counts[outcome(r)] += 1
    return counts
