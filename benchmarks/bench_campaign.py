"""Campaign throughput: the same 40-run campaign on 1 and on 2 local workers.

The campaign is ``--runs`` lockstep (firmware-in-the-loop) spirals of ``--duration`` s, one
per seed. Prints, as multiples of the calib yardstick (:mod:`calib`) and in seconds: the
runs one after another in this process through the task function (no engine: the bare
run), then for each worker count the cluster's start, the campaign's wall time from the
first submission to the last row, runs per second, and the engine's overhead per run
against the bare run (in wall time, and in CPU time, which a shared machine's load does
not change); then the speed-up of 2 workers over 1 (aim: ≥ 1.8× on two cores), and
one ``tasr-fil run`` of the same config as a separate process (what a by-hand loop pays per
run). Usage: ``python benchmarks/bench_campaign.py [--runs 40] [--duration 10]
[--workers 1 2]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from calib import Yardstick

from hil_bridge.campaign import cluster, design, engine, spec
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

    start_s: float  # [s] the cluster's start
    wall_s: float  # [s] first submission to last row
    client_cpu_s: float  # [s] CPU of this process (the client and the scheduler) meanwhile
    worker_cpu_s: float  # [s] CPU of the worker processes meanwhile


def _on_cluster(d: design.Design, workers: int, folder: Path) -> Measured:
    t0 = time.perf_counter()
    with cluster.connect(workers=workers, dashboard=None) as client:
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


def main() -> None:
    """Run and print."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--mode", default="lockstep", choices=("lockstep", "inprocess"))
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    yard = Yardstick()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        d = _campaign(folder, args.runs, args.duration, args.mode)
        campaign_task.run_row(d.rows[0].config)  # imports and caches warmed, as on a worker
        bare, bare_cpu = _bare(d)
        per_run = bare / args.runs
        results = {w: _on_cluster(d, w, folder) for w in args.workers}
        one_process = _subprocess_run(args.duration, args.mode)
    yard.finish()
    print(
        f"campaign of {args.runs} {args.mode} spirals of {args.duration:g} s, one per seed; "
        f"{cluster.default_workers()} cores"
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


if __name__ == "__main__":
    main()
