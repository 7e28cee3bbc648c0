"""``tasr-fil campaign``: many runs over a parameter space, on a Dask cluster.

::

    tasr-fil campaign CAMPAIGN.toml|NAME [--out DIR] [--max-runs N] [--scheduler ADDR]
                      [--workers N] [--fresh] [--check] [--quiet]
    tasr-fil campaign --list
    tasr-fil campaign rerun DIR ROW [--out RERUN_DIR]
    tasr-fil campaign report DIR

The first form runs the campaign (docs/campaigns.md) into ``DIR``: ``results.parquet``
(one row per run, written as the runs finish; the rows already there are skipped by config
hash unless ``--fresh``), ``report.md`` and its figures, ``runs/row-N/`` where ``[keep]``
asks, ``campaign.toml`` (the file it ran) and, for a catalogue axis with replay faults,
``baseline/`` (the fault-free base run they replay, recorded before the first row).
``rerun`` runs one row again with its recording and figures, as ``tasr-fil run`` does, and
checks that its summary.json is the row's byte for byte (exit 1 if not). ``report`` draws
the report again from the table. Exit 0 when the campaign completed (``--check``: 1 if a
run did not pass), 2 for bad input or a cluster that cannot be used, 130 on Ctrl-C (every
finished row kept).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hil_bridge import outputs
from hil_bridge.campaign import design, fault_axis, rows, spec, table
from hil_bridge.commands._args import RUNS_DIR
from hil_bridge.errors import CampaignError, ScenarioError

if TYPE_CHECKING:
    from hil_bridge.campaign import engine

SPEC_FILE = "campaign.toml"
META_FILE = "campaign.json"
RERUN_DIR = "rerun"
EXIT_NOT_PASSED = 1
ACTIONS = ("rerun", "report")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The campaign (or rerun/report and their operands) and the options."""
    parser.add_argument(
        "target",
        nargs="?",
        help=f"a campaign file or a built-in name ({', '.join(spec.builtin_names())}); "
        "or 'rerun DIR ROW', 'report DIR'",
    )
    parser.add_argument("operands", nargs="*", help=argparse.SUPPRESS)
    parser.add_argument("--list", action="store_true", help="list the built-in campaigns")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: runs/<campaign name>; for rerun: DIR/rerun/row-N)",
    )
    parser.add_argument(
        "--max-runs", type=int, default=None, metavar="N", help="the first N rows only"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="an existing Dask scheduler, e.g. tcp://HOST:8786 (default: [campaign] "
        "scheduler, else a local cluster)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="worker processes of the local cluster (default: one per core)",
    )
    parser.add_argument(
        "--dashboard",
        default=None,
        metavar="ADDR",
        help="the local cluster's dashboard address (default 127.0.0.1:8787, or the next free "
        "port; 'none' for no dashboard)",
    )
    parser.add_argument("--fresh", action="store_true", help="start the table over")
    parser.add_argument("--check", action="store_true", help="exit 1 if a run did not pass")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Dispatch: --list, rerun, report, or run a campaign."""
    if args.list:
        return _list()
    if args.target is None:
        raise ScenarioError(
            "campaign", "(none)", "a campaign file, a built-in name, --list, rerun or report"
        )
    if args.target in ACTIONS and not Path(args.target).exists():
        if args.target == "rerun":
            return _rerun(args)
        return _report(args)
    if args.operands:
        raise ScenarioError("campaign", " ".join(args.operands), "one campaign (no more operands)")
    return _campaign(args)


def _list() -> int:
    for name in spec.builtin_names():
        s = spec.load(name)
        print(f"{name:<20} {design.size(s):>6} runs  {s.description}")
    return 0


def _positive(value: int | None, option: str) -> None:
    if value is not None and value < 1:
        raise ScenarioError(option, value, "an integer >= 1", "command line")


def _campaign(args: argparse.Namespace) -> int:
    # Dask, pyarrow and matplotlib: loaded only when a campaign runs
    from hil_bridge.campaign import cluster, engine, report  # noqa: PLC0415

    s = spec.load(args.target)
    _positive(args.max_runs, "--max-runs")
    _positive(args.workers, "--workers")
    scheduler = args.scheduler if args.scheduler is not None else s.scheduler
    spec.check_scheduler(scheduler, "--scheduler")
    out: Path = args.out if args.out is not None else RUNS_DIR / s.name
    # a design that replays the baseline is checked once the baseline is in DIR
    d = None if s.recordings_needed() else design.build(s, args.max_runs)
    outputs.prepare_dir(out)
    with table.locked(out):
        if d is None:
            d = design.build(s, args.max_runs, _baseline(s, out, args.fresh))
        _write_spec(s, d, out)
        print(_header(d, out))
        wanted = cluster.DEFAULT_DASHBOARD if args.dashboard is None else args.dashboard
        dashboard = None if wanted.lower() in ("none", "") else wanted
        t0 = time.perf_counter()
        pending = engine.todo(d, out, args.fresh)
        try:
            if pending:
                result = _on_cluster(
                    args, d=d, out=out, pending=pending, scheduler=scheduler, dashboard=dashboard
                )
            else:
                result = engine.Outcome(engine.collect(d, out), skipped=len(d.rows))
                print(f"every row is in the table already ({len(d.rows)}): no run")
        except KeyboardInterrupt:
            kept = len(table.read(out))
            print(
                f"interrupted: {kept} rows kept in {out / table.RESULTS}; the same command "
                "resumes the campaign",
                file=sys.stderr,
            )
            raise
        wall = time.perf_counter() - t0
    print(_footer(result, wall, out))
    written = report.write(s, result.rows, out, str(out))
    print(f"report: {written[0]} ({len(written) - 1} figures)")
    if result.mismatched:
        print(
            f"warning: rows {', '.join(map(str, result.mismatched))} gave another summary when "
            "run again with their recording",
            file=sys.stderr,
        )
    counts = engine.tally(result.rows)
    if args.check and counts["passed"] != len(result.rows):
        return EXIT_NOT_PASSED
    return 0


def _on_cluster(
    args: argparse.Namespace,
    *,
    d: design.Design,
    out: Path,
    pending: list[design.DesignRow],
    scheduler: str,
    dashboard: str | None,
) -> engine.Outcome:
    from hil_bridge.campaign import cluster, engine  # noqa: PLC0415
    from hil_bridge.commands import campaign_task  # noqa: PLC0415  # runs the modes

    warm = functools.partial(campaign_task.warm, d.base.mode)
    with cluster.connect(scheduler, args.workers, dashboard, warm) as client:
        n_workers = len(client.scheduler_info()["workers"])
        where = f"scheduler {scheduler}" if scheduler else "a local cluster"
        print(f"cluster: {where}, {n_workers} worker processes")
        link = cluster.dashboard_link(client)
        if link and (scheduler or dashboard is not None):
            print(f"dashboard: {link}")
        sys.stdout.flush()
        return engine.run(
            d,
            client,
            out,
            campaign_task.run_row,
            campaign_task.record_row,
            fresh=args.fresh,
            progress=not args.quiet,
            rows_to_run=pending,
        )


def _baseline(s: spec.CampaignSpec, out: Path, fresh: bool) -> dict[str, Path]:
    """The baseline recordings in ``out`` (recorded now when missing, or with ``--fresh``):
    the fault-free base run, whose frames the catalogue axis's replay faults replay."""
    paths = fault_axis.baseline_paths(out)
    needed = {what: paths[what] for what in s.recordings_needed()}
    if not fresh and all(p.is_file() for p in needed.values()):
        return needed
    from hil_bridge.commands import campaign_task  # noqa: PLC0415  # runs the modes

    folder = next(iter(needed.values())).parent
    t0 = time.perf_counter()
    files = campaign_task.record_row(design.baseline_config(s), recording=True, figures=False)
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)
    missing = [str(p) for p in needed.values() if not p.is_file()]
    if missing:
        raise CampaignError(f"the baseline run wrote no {', '.join(missing)}")
    print(
        f"baseline: the fault-free base run recorded in {folder}/ in "
        f"{time.perf_counter() - t0:.1f} s (the replay faults replay it)"
    )
    return needed


def _header(d: design.Design, out: Path) -> str:
    s = d.spec
    axes = ", ".join(f"{a.label} ({len(a.points) or a.kind})" for a in s.axes) or "none"
    mode = d.base.mode
    n = len(d.rows)
    of = f" of {d.total}" if n + d.duplicates < d.total else ""
    dup = f" ({d.duplicates} duplicate configs dropped)" if d.duplicates else ""
    return (
        f"campaign {s.name}: {n} runs{of}{dup} of {s.base} in {mode} mode; axes {axes}; "
        f"results in {out / table.RESULTS}"
    )


def _footer(result: engine.Outcome, wall: float, out: Path) -> str:
    from hil_bridge.campaign import engine  # noqa: PLC0415

    c = engine.tally(result.rows)
    ran = result.ran
    rate = f" ({ran / result.wall_s:.2f} runs/s)" if ran and result.wall_s > 0 else ""
    return (
        f"{len(result.rows)} rows: {c['passed']} passed, {c['failed']} failed, {c['error']} "
        f"errors, {c['lost']} lost; ran {ran} in {result.wall_s:.1f} s{rate}, skipped "
        f"{result.skipped} already in the table; {wall:.1f} s with the cluster's start"
        + (
            f"; kept {len(result.kept)} recordings in {out / engine.RUNS_DIR}"
            if result.kept
            else ""
        )
    )


def _write_spec(s: spec.CampaignSpec, d: design.Design, out: Path) -> None:
    previous = out / SPEC_FILE
    if previous.exists() and previous.read_text(encoding="utf-8") != s.text:
        print(
            f"note: {previous} differs from {s.source}: the rows whose config is unchanged are "
            "kept, the report covers this campaign's rows"
        )
    previous.write_text(s.text, encoding="utf-8")
    meta = {
        "name": s.name,
        "source": s.source,
        "base": d.base.source,
        "rows": len(d.rows),
        "total": d.total,
    }
    outputs.write_json(out / META_FILE, meta)


def _saved_spec(folder: Path) -> spec.CampaignSpec:
    path = folder / SPEC_FILE
    if not path.is_file():
        raise CampaignError(f"{folder} holds no campaign ({SPEC_FILE} is missing)")
    meta: dict[str, Any] = {}
    if (folder / META_FILE).is_file():
        meta = json.loads((folder / META_FILE).read_text(encoding="utf-8"))
    return spec.parse(
        path.read_text(encoding="utf-8"), str(path), None, str(meta.get("name", folder.name))
    )


def _operand_dir(args: argparse.Namespace, count: int, usage: str) -> tuple[Path, list[str]]:
    if len(args.operands) != count:
        raise ScenarioError(args.target, " ".join(args.operands) or "(none)", usage, "command line")
    folder = Path(args.operands[0])
    if not (folder / table.RESULTS).is_dir():
        raise CampaignError(f"{folder} holds no results table ({table.RESULTS} is missing)")
    return folder, list(args.operands[1:])


def _find_row(all_rows: list[dict[str, Any]], which: str, folder: Path) -> dict[str, Any]:
    if which.isdigit():
        found = [r for r in all_rows if r["row"] == int(which)]
    else:
        found = [r for r in all_rows if str(r["config_hash"]).startswith(which.lower())]
    if not found:
        raise CampaignError(
            f"row {which} is not in {folder / table.RESULTS} (rows 0..{len(all_rows) - 1} "
            "or a config hash prefix)"
        )
    if len(found) > 1:
        hashes = ", ".join(str(r["config_hash"])[:12] for r in found)
        raise CampaignError(f"row {which} names several runs ({hashes}): give a config hash prefix")
    return found[0]


def _rerun(args: argparse.Namespace) -> int:
    folder, (which,) = _operand_dir(args, 2, "rerun DIR ROW (a row number or a config hash prefix)")
    row = _find_row(table.read(folder), which, folder)
    cfg = rows.config_from_json(str(row["config_json"]))
    n = int(row["row"])
    out: Path = args.out if args.out is not None else folder / RERUN_DIR / f"row-{n:06d}"
    outputs.prepare_dir(out)
    varied = [
        f"{k.removeprefix(rows.AXIS_PREFIX)} = {v}"
        for k, v in row.items()
        if k.startswith(rows.AXIS_PREFIX)
    ]
    print(f"row {n} of {folder}: {cfg.name}, {', '.join(varied) or 'no axis'}")
    from hil_bridge.commands import campaign_task  # noqa: PLC0415  # runs the modes

    result = campaign_task.run_config(cfg, out)
    print(outputs.format_table(result.summary))
    written = sorted(p.name for p in out.iterdir())
    print(f"\nwrote {len(written)} files to {out}/: {', '.join(written)}")
    got = (out / "summary.json").read_text(encoding="utf-8")
    if row["status"] != "ok" or row["summary_json"] is None:
        print(f"row {n} had status {row['status']} ({row['error']}): nothing to compare")
        return EXIT_NOT_PASSED
    if got != row["summary_json"]:
        print(f"summary.json DIFFERS from row {n} of the table", file=sys.stderr)
        return EXIT_NOT_PASSED
    print(f"summary.json is byte-identical to row {n} of the table")
    return 0


def _report(args: argparse.Namespace) -> int:
    from hil_bridge.campaign import report  # noqa: PLC0415

    folder, _ = _operand_dir(args, 1, "report DIR")
    s = _saved_spec(folder)
    all_rows = table.read(folder)
    written = report.write(s, all_rows, folder, str(folder))
    print(f"report: {written[0]} ({len(all_rows)} rows, {len(written) - 1} figures)")
    return 0
