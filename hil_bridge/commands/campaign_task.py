"""The tasks a campaign hands its Dask workers: a config in, the run's summary out.

Workers import this module by its path (``hil_bridge.commands.campaign_task``), so a
worker needs only the installed package. It lives in the commands layer because it runs
the modes (:mod:`hil_bridge.modes`); the engine (:mod:`hil_bridge.campaign`) knows none.

:func:`run_row` runs a config as ``tasr-fil run`` does, writing no files, and returns
summary.json's exact text; :func:`record_row` runs it again into a temporary folder with
the outputs ``tasr-fil run`` writes and returns the files asked for, as bytes (a worker on
another machine shares no folder with the client). :func:`warm` is what each worker does
once as it joins (:class:`hil_bridge.campaign.cluster.WarmUp`).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil_bridge import outputs
from hil_bridge.commands import run as run_command
from hil_bridge.config import Config
from hil_bridge.errors import CampaignError
from hil_bridge.summary import RunResult

WARM_SCENARIO = "spiral"
WARM_S = 0.2  # [s] simulated: a run that passes every first-call path and costs little
RECORDING_FILES = ("run.mcap", "run.tlog", "run.log", "timeseries.npz", "timeseries.csv")
ALWAYS_KEPT = ("summary.json", "run_info.json")
FIGURE_PREFIX = "fig_"


def _worker() -> str | None:
    """The Dask worker running this task, or None outside one."""
    try:
        from distributed import get_worker  # noqa: PLC0415  # only on a worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return None


def _lockstep(cfg: Config) -> RunResult:
    from hil_bridge.modes import lockstep  # noqa: PLC0415  # only the chosen mode is loaded

    return lockstep.run(cfg).run  # no folder: no recording


def _inprocess(cfg: Config) -> RunResult:
    from hil_bridge.modes import inprocess  # noqa: PLC0415

    return inprocess.run(cfg)


# the modes a campaign runs (real time is paced by the wall clock: not a pure function)
NO_FILES: dict[str, Callable[[Config], RunResult]] = {
    "lockstep": _lockstep,
    "inprocess": _inprocess,
}


def run_config(cfg: Config, out: Path | None) -> RunResult:
    """One run in the config's mode, as ``tasr-fil run``: into ``out`` if given, else no files."""
    if cfg.mode not in NO_FILES:
        raise CampaignError(f"mode = {cfg.mode!r} cannot run in a campaign")
    if out is None:
        return NO_FILES[cfg.mode](cfg)
    result = run_command.MODES[cfg.mode](cfg, None, out).run
    outputs.write_run(result, out)
    return result


def warm(mode: str = "lockstep") -> None:
    """Import the run code of ``mode`` and make one short fault-free run, so that the
    imports and first-call caches (the CAN database, the firmware's tables) are paid once
    per worker process and not by its first row."""
    from hil_bridge import config  # noqa: PLC0415

    values = {"duration_s": WARM_S, "mode": mode, "output.figures": False}
    run_config(config.replace_values(config.load(WARM_SCENARIO), **values), None)


def run_row(cfg: Config) -> dict[str, Any]:
    """Run ``cfg`` (no files); its outcome: status, error, summary.json's text, wall time."""
    t0 = time.perf_counter()
    try:
        result = run_config(cfg, None)
        text = outputs.json_text(result.summary.as_dict())
    except Exception as exc:  # a run that raises is a row with its error, not a dead campaign
        detail = " ".join(str(exc).split())
        return {
            "status": "error",
            "error": f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__,
            "summary_json": None,
            "wall_s": time.perf_counter() - t0,
            "worker": _worker(),
        }
    return {
        "status": "ok",
        "error": None,
        "summary_json": text,
        "wall_s": result.wall_s,
        "worker": _worker(),
    }


def record_row(cfg: Config, recording: bool, figures: bool) -> dict[str, bytes]:
    """Run ``cfg`` with its outputs; summary.json and the recordings/figures asked for."""
    with tempfile.TemporaryDirectory(prefix="tasr-campaign-") as tmp:
        out = Path(tmp)
        run_config(cfg, out)
        kept: dict[str, bytes] = {}
        for path in sorted(out.iterdir()):
            name = path.name
            if (
                name in ALWAYS_KEPT
                or (recording and name in RECORDING_FILES)
                or (figures and name.startswith(FIGURE_PREFIX))
            ):
                kept[name] = path.read_bytes()
        return kept
