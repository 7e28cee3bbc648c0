"""The design: every run of a campaign, as a typed config with its content hash.

The grid axes are crossed in the file's order (the first axis varies slowest); the sampled
axes form one design of ``[sampling] count`` points — independent uniform draws
(``random``) or a Latin hypercube (each axis cut into ``count`` equal strata, one point in
each, the strata shuffled per axis) — crossed with the grid, innermost. The draws come from
``numpy.random.default_rng([sampling.seed, 8])`` (stream 8: the streams 1-7 are the run's own,
see :mod:`hil_bridge.assembly`), so a design repeats exactly.

Each row's config is the base scenario, then ``[set]``, then the row's axis values, with
``output.mcap`` and ``output.figures`` on: a campaign's run writes no files, and
``tasr-fil campaign rerun`` of the same config records and draws it. A catalogue axis's
values (an entry's name and its start) become the entry's fault table and rig
(:func:`.fault_axis.config_values`); its replay faults replay the baseline recordings
handed to :func:`build` (:func:`baseline_config` is the run that records them).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hil_bridge import config
from hil_bridge.campaign import fault_axis, rows
from hil_bridge.campaign.spec import MAX_ROWS, Axis, CampaignSpec
from hil_bridge.config import Config, ParamValue
from hil_bridge.errors import ScenarioError

SAMPLER_STREAM = 8
OUTPUTS_ON = {"output.mcap": True, "output.figures": True}
MODES_REFUSED = {"realtime": "paced by the wall clock, so not a pure function of its config"}


@dataclass(frozen=True, slots=True)
class DesignRow:
    """One run of the campaign."""

    index: int
    values: dict[str, ParamValue]  # every varied key → its value in this run
    config: Config
    config_json: str
    config_hash: str


@dataclass(frozen=True, slots=True)
class Design:
    """The rows of a campaign (duplicates of an earlier row's config dropped)."""

    spec: CampaignSpec
    base: Config
    rows: tuple[DesignRow, ...]
    total: int  # rows of the full design, before --max-runs
    duplicates: int  # rows dropped because an earlier row had the same config


def _grid(axes: list[Axis]) -> list[dict[str, ParamValue]]:
    points: list[dict[str, ParamValue]] = [{}]
    for axis in axes:
        points = [
            {**p, **dict(zip(axis.keys, point, strict=True))}
            for p in points
            for point in axis.points
        ]
    return points


def _unit_draws(method: str, count: int, rng: np.random.Generator) -> np.ndarray[Any, Any]:
    if method == "latin-hypercube":
        return (rng.permutation(count) + rng.random(count)) / count
    return rng.random(count)


def _sample_value(axis: Axis, u: float) -> tuple[ParamValue, ...]:
    if axis.kind == "uniform":
        return (axis.low + u * (axis.high - axis.low),)
    if axis.kind == "integers":
        span = int(axis.high) - int(axis.low) + 1
        return (int(axis.low) + min(math.floor(u * span), span - 1),)
    n = len(axis.points)
    return axis.points[min(math.floor(u * n), n - 1)]


def _samples(spec: CampaignSpec, axes: list[Axis]) -> list[dict[str, ParamValue]]:
    if spec.sampling is None or not axes:
        return [{}]
    s = spec.sampling
    rng = np.random.default_rng([s.seed, SAMPLER_STREAM])
    draws = {a.label: _unit_draws(s.method, s.count, rng) for a in axes}
    out = []
    for i in range(s.count):
        point: dict[str, ParamValue] = {}
        for a in axes:
            point.update(zip(a.keys, _sample_value(a, float(draws[a.label][i])), strict=True))
        out.append(point)
    return out


def size(spec: CampaignSpec) -> int:
    """The number of rows of the full design."""
    n = math.prod(len(a.points) for a in spec.axes if not a.sampled)
    return n * (spec.sampling.count if spec.sampling is not None else 1)


def _base(spec: CampaignSpec) -> Config:
    where = f"{spec.source}: campaign.base"
    try:
        base = config.load(spec.base_scenario())
    except ScenarioError as exc:
        raise ScenarioError(exc.key, exc.value, exc.allowed, f"{where} ({exc.where})") from None
    return _with(base, {**spec.settings, **OUTPUTS_ON}, f"{spec.source}: [set]")


def baseline_config(spec: CampaignSpec) -> Config:
    """The fault-free base run whose recordings a catalogue axis's replay faults replay."""
    base = _base(spec)
    where = f"{spec.source}: the baseline"
    return _with(base, {"fault": [], "output.figures": False}, where)


def _with(cfg: Config, values: dict[str, Any], where: str) -> Config:
    """``cfg`` with ``values`` set and the cross-key rules checked; refusals name ``where``."""
    try:
        out = config.replace_values(cfg, **values)
    except ScenarioError as exc:
        raise ScenarioError(exc.key, exc.value, exc.allowed, where) from None
    if out.mode in MODES_REFUSED:
        raise ScenarioError(
            "mode",
            out.mode,
            f"lockstep or inprocess in a campaign ({MODES_REFUSED[out.mode]})",
            where,
        )
    if out.gcs.url:
        raise ScenarioError(
            "gcs.url",
            out.gcs.url,
            "'' in a campaign (runs on many workers share no endpoint)",
            where,
        )
    return out


def build(
    spec: CampaignSpec,
    max_runs: int | None = None,
    recordings: Mapping[str, Path] | None = None,
) -> Design:
    """Every row's config, checked; only the first ``max_runs`` rows when given.

    ``recordings`` (``tlog``, ``log``: the baseline's files) are what a catalogue axis's
    replay faults replay; a design that needs them refuses to build without them.
    """
    total = size(spec)
    if total > MAX_ROWS:
        raise ScenarioError(
            "axis", f"{total} runs", f"a design of at most {MAX_ROWS} runs", spec.source
        )
    base = _base(spec)
    grid = _grid([a for a in spec.axes if not a.sampled])
    samples = _samples(spec, [a for a in spec.axes if a.sampled])
    order = spec.axis_keys()
    catalogue = spec.catalogue_axis() is not None
    out: list[DesignRow] = []
    seen: set[str] = set()
    duplicates = 0
    limit = total if max_runs is None else min(max_runs, total)
    for index, (g, smp) in enumerate(itertools.product(grid, samples)):
        if index >= limit:
            break
        values = {k: {**g, **smp}[k] for k in order}
        shown = ", ".join(f"{k} = {v!r}" for k, v in values.items())
        where = f"{spec.source}: row {index} ({shown})"
        applied = fault_axis.config_values(values, recordings, where) if catalogue else values
        cfg = _with(base, applied, where) if applied else base
        text = rows.config_json(cfg)
        digest = rows.config_hash(text)
        if digest in seen:
            duplicates += 1
            continue
        seen.add(digest)
        out.append(DesignRow(index, values, cfg, text, digest))
    return Design(spec, base, tuple(out), total, duplicates)
