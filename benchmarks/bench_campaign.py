"""Campaign throughput: the same 40-run campaign on 1 and on 2 local workers, and where the
engine's overhead goes.

The campaign is ``--runs`` lockstep (firmware-in-the-loop) spirals of ``--duration`` s, one
per seed. Prints the machine's load average before and after and the calib yardstick
(:mod:`calib`); then, in seconds and as multiples of calib:

- the runs one after another in this process through the task function (no engine: the
  bare run, warmed as a worker is);
- for each worker count: the cluster's start (the workers warmed: the run code imported
  and one short run made), the campaign's wall time from the first submission to the last
  row, runs per second, and the engine's overhead per run against the bare run, in wall
  time and in CPU time (which another process's load changes less);
- the speed-up of 2 workers over 1 (aim: ≥ 1.8× on two cores);
- one ``tasr-fil run`` of the same config as its own process (what a by-hand loop pays);
- the parts of the overhead, each measured alone: a fresh worker's imports and first run
  (what the warm-up takes out of the first row), a row's config hash, its table row, a
  Parquet part and the merge at the end, a task's round trip with a real config and a
  real result (scheduling and transfer), and the CPU an idle local cluster burns per
  second with Dask's defaults and with the campaign's :data:`cluster.LOCAL_CONFIG`.

Usage: ``python benchmarks/bench_campaign.py [--runs 40] [--duration 10] [--workers 1 2]
[--no-parts]``.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from calib import Yardstick
from distributed import as_completed

from hil_bridge.campaign import cluster, design, engine, rows, spec, table
from hil_bridge.commands import campaign_task

CAMPAIGN = """
[campaign]
name = "bench"
base = "spiral"
[set]
duration_s = {duration}
mode = "{mode}"
[[axis]]
key = "seed"
range = [0, {runs}]
[criteria]
tracking = 'firmware_state.final == "TRACKING"'
"""
IDLE_S = 5.0  # [s] an idle cluster is watched this long
ROUND_TRIPS = 40  # no-op tasks timed
FRESH_IMPORTS = """
import json, time
t0 = time.perf_counter()
from hil_bridge.commands import campaign_task
from hil_bridge.modes import {mode}
t1 = time.perf_counter()
campaign_task.warm({mode!r})
print(json.dumps([t1 - t0, time.perf_counter() - t1]))
"""


def _campaign(folder: Path, runs: int, duration: float, mode: str) -> design.Design:
    path = folder / "bench.toml"
    path.write_text(CAMPAIGN.format(runs=runs, duration=duration, mode=mode), encoding="utf-8")
    return design.build(spec.load(str(path)))


def _bare(d: design.Design) -> tuple[float, float]:
    """(wall [s], CPU [s]) of the runs one after another in this process."""
    t0, c0 = time.perf_counter(), time.process_time()
    for r in d.rows:
        result = campaign_task.run_row(r.config)
        assert result["status"] == "ok", result["error"]
    return time.perf_counter() - t0, time.process_time() - c0


@dataclass(frozen=True)
class Measured:
    """One campaign on a local cluster."""

    start_s: float  # [s] the cluster's start, the workers' warm-up included
    wall_s: float  # [s] first submission to last row
    client_cpu_s: float  # [s] CPU of this process (the client and the scheduler) meanwhile
    worker_cpu_s: float  # [s] CPU of the worker processes meanwhile


def _on_cluster(d: design.Design, workers: int, folder: Path) -> Measured:
    t0 = time.perf_counter()
    warm = functools.partial(campaign_task.warm, d.base.mode)
    with cluster.connect(workers=workers, dashboard=None, warm=warm) as client:
        start = time.perf_counter() - t0
        out = folder / f"out-{workers}"
        before = client.run(time.process_time)
        c0 = time.process_time()
        outcome = engine.run(d, client, out, campaign_task.run_row, progress=False, fresh=True)
        client_cpu = time.process_time() - c0
        after = client.run(time.process_time)
    assert outcome.ran == len(d.rows) and engine.tally(outcome.rows)["passed"] == len(d.rows)
    worker_cpu = sum(after[w] - before[w] for w in after)
    return Measured(start, outcome.wall_s, client_cpu, worker_cpu)


def _subprocess_run(duration: float, mode: str) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "hil_bridge", "run", "spiral", "--quiet", "--out", tmp]
        for kv in (f"duration_s={duration}", f"mode={mode}", "output.figures=false"):
            argv += ["--set", kv]
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True, timeout=600)
        return time.perf_counter() - t0


# --- the parts of the overhead ---------------------------------------------------------------


def _cpu_ms(fn: Any, n: int) -> float:
    """[ms] CPU of one call of ``fn(i)``, the mean of ``n``."""
    c0 = time.process_time()
    for i in range(n):
        fn(i)
    return 1000 * (time.process_time() - c0) / n


def _echo(cfg: object, result: dict[str, Any]) -> dict[str, Any]:
    """A task that takes a config and returns a real-sized result, doing nothing."""
    return result


def _round_trip(d: design.Design, result: dict[str, Any]) -> tuple[float, float]:
    """([ms] wall, [ms] client CPU) per no-op task with a real config and result, 1 worker."""
    with cluster.connect(workers=1, dashboard=None) as client:
        (fut,) = client.scatter([result])  # type: ignore[no-untyped-call]  # sent once
        t0, c0 = time.perf_counter(), time.process_time()
        futs = [
            client.submit(_echo, d.rows[i % len(d.rows)].config, fut, pure=False)
            for i in range(ROUND_TRIPS)
        ]
        for f in as_completed(futs, loop=client.loop):  # type: ignore[no-untyped-call]
            f.result()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return 1000 * wall / ROUND_TRIPS, 1000 * cpu / ROUND_TRIPS


def _idle(local_config: dict[str, object]) -> tuple[float, float]:
    """([ms/s] client process, [ms/s] per worker) CPU of an idle local cluster of 2."""
    saved = cluster.LOCAL_CONFIG
    cluster.LOCAL_CONFIG = local_config
    try:
        with cluster.connect(workers=2, dashboard=None) as client:
            time.sleep(1.0)  # the start's work done
            before, c0, t0 = client.run(time.process_time), time.process_time(), time.perf_counter()
            time.sleep(IDLE_S)
            after, c1, t1 = client.run(time.process_time), time.process_time(), time.perf_counter()
    finally:
        cluster.LOCAL_CONFIG = saved
    per_worker = sum(after[w] - before[w] for w in after) / len(after)
    return 1000 * (c1 - c0) / (t1 - t0), 1000 * per_worker / (t1 - t0)


def _parts(d: design.Design, folder: Path, mode: str) -> list[str]:
    """Each part of the overhead, measured alone, as lines to print."""
    fresh = subprocess.run(
        [sys.executable, "-c", FRESH_IMPORTS.format(mode=mode)],
        check=True, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    imports_s, first_s = json.loads(fresh.stdout.strip().splitlines()[-1])
    n = len(d.rows)
    hash_ms = _cpu_ms(lambda i: rows.config_hash(rows.config_json(d.rows[i].config)), n)
    result = campaign_task.run_row(d.rows[0].config)
    row_ms = _cpu_ms(lambda i: engine.make_row(d, d.rows[i], result, "w"), n)
    made = [engine.make_row(d, r, result, "w") for r in d.rows]
    t = table.ResultsTable(folder / "parts", fresh=True)

    def one_part(i: int) -> None:
        t.append(made[i])
        t.flush()

    part_ms = _cpu_ms(one_part, n)
    reread_ms = _cpu_ms(lambda i: table.read(folder / "parts"), 1)  # the merge by reading back
    merge_ms = _cpu_ms(lambda i: t.compact(), 1)
    trip_ms, trip_cpu_ms = _round_trip(d, result)
    default_client, default_worker = _idle({})
    tuned_client, tuned_worker = _idle(cluster.LOCAL_CONFIG)
    return [
        f"  a fresh worker's imports of the run code {imports_s:.2f} s and its first short run "
        f"{first_s:.2f} s: paid once per worker by the warm-up, in the cluster's start",
        f"  config JSON and hash {hash_ms:.2f} ms per row (the design, before any submission); "
        f"the table row (criteria, flattening) {row_ms:.2f} ms",
        f"  Parquet: {part_ms:.1f} ms per part whatever its rows (batched: a part per "
        f"{table.FLUSH_INTERVAL_S:g} s at most); merging {n} one-row parts at the end "
        f"{merge_ms:.0f} ms from memory, {reread_ms:.0f} ms to read them back",
        f"  a task's round trip with a real config and result ({len(json.dumps(result))} B): "
        f"{trip_ms:.1f} ms wall, {trip_cpu_ms:.1f} ms CPU of the client and scheduler",
        f"  an idle local cluster of 2: Dask's defaults {default_client:.0f} ms/s client and "
        f"scheduler + {default_worker:.0f} ms/s per worker; the campaign's config "
        f"{tuned_client:.0f} + {tuned_worker:.0f} ms/s",
    ]


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f}"


def main() -> None:
    """Run and print."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--mode", default="lockstep", choices=("lockstep", "inprocess"))
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-parts", action="store_true", help="skip the overhead's parts")
    args = ap.parse_args()
    load_before = _load()
    yard = Yardstick()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        d = _campaign(folder, args.runs, args.duration, args.mode)
        campaign_task.warm(args.mode)  # as a worker is warmed
        bare, bare_cpu = _bare(d)
        per_run = bare / args.runs
        results = {w: _on_cluster(d, w, folder) for w in args.workers}
        one_process = _subprocess_run(args.duration, args.mode)
        parts = [] if args.no_parts else _parts(d, folder, args.mode)
    yard.finish()
    print(
        f"campaign of {args.runs} {args.mode} spirals of {args.duration:g} s, one per seed; "
        f"{cluster.default_workers()} cores; {load_before} before, {_load()} after"
    )
    print(yard.line())
    cpu_per_run = bare_cpu / args.runs
    print(
        f"bare runs, one after another in one process: {yard.multiple(bare)}; "
        f"{yard.multiple(per_run)} per run, {args.runs / bare:.2f} runs/s; CPU "
        f"{cpu_per_run:.2f} s per run"
    )
    rates = {}
    for w, m in results.items():
        rates[w] = args.runs / m.wall_s
        overhead = m.wall_s * w / args.runs - per_run
        worker_extra = m.worker_cpu_s / args.runs - cpu_per_run
        print(
            f"{w} worker{'s' if w > 1 else ''}: cluster start {m.start_s:.2f} s; campaign "
            f"{yard.multiple(m.wall_s)}, {rates[w]:.2f} runs/s; wall overhead per run "
            f"{1000 * overhead:+.0f} ms ({100 * overhead / per_run:+.1f} % of a bare run); CPU "
            f"per run: workers {1000 * worker_extra:+.0f} ms over the bare run, client and "
            f"scheduler {1000 * m.client_cpu_s / args.runs:.0f} ms"
        )
    if 1 in rates and 2 in rates:
        print(f"speed-up of 2 workers over 1: {rates[2] / rates[1]:.2f}x (aim ≥ 1.8x)")
    print(
        f"one `tasr-fil run` of the same config as its own process (mcap on, no figures): "
        f"{one_process:.2f} s, {one_process - per_run:+.2f} s over the bare run"
    )
    if parts:
        print("the overhead's parts, each measured alone:")
        print("\n".join(parts))


if __name__ == "__main__":
    main()
