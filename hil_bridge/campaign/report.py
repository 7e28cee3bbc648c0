"""The campaign report: report.md and its figures, from the results table alone.

Sections: the counts and each criterion's; the ``[[expect]]`` claims with their verdicts;
for a catalogue axis, the faults × start time table (how many runs of each entry reacted
as documented, and what the others did); pass/fail heat maps over each pair of axes (the
seed axis is replication, not a dimension: it is pooled); for a ``controller`` axis, the
controllers side by side along every numeric axis; the distributions of the ``[report]
metrics``; the worst runs with the command that reruns each; the errors. A sampled numeric
axis is cut into equal bins. matplotlib is imported only here.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import matplotlib
import numpy as np

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from hil_bridge.campaign import fault_axis
from hil_bridge.campaign import rows as rowcols
from hil_bridge.campaign.progress import outcome
from hil_bridge.campaign.spec import SEED_KEY, Axis, CampaignSpec, Expectation

DPI = 110  # [dot/in]
MAX_BINS = 6  # bins of a sampled numeric axis
WORST = 10  # runs listed as the worst
MAX_ERRORS = 10  # distinct error messages listed
CONTROLLER_KEY = "controller"
MAX_LABEL = 24  # [characters] a longer axis value is shown as #n, with a legend
MAX_COLUMNS = 12  # levels: an axis with more goes down a heat map, not across
CELL_IN = (0.9, 0.6, 0.3)  # [in] a heat map's column, row, and row of a long axis
Row = Mapping[str, Any]


@dataclass(frozen=True, slots=True)
class Levels:
    """The values (or bins) of one axis, in order, and how to find a row's."""

    axis: Axis
    labels: tuple[str, ...]
    numbers: tuple[float, ...] | None  # the numeric value of each level, where numeric
    index: Callable[[Row], int | None]
    legend: tuple[tuple[str, str], ...] = ()  # (short label, the value) of long values


def _axis_value(row: Row, key: str) -> Any:
    value = row.get(f"{rowcols.AXIS_PREFIX}{key}")
    return value


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def levels(axis: Axis) -> Levels:
    """The levels of ``axis``: its grid points, or equal bins of a sampled number."""
    if axis.kind in ("uniform", "integers"):
        key = axis.keys[0]
        span = axis.high - axis.low
        n = MAX_BINS if axis.kind == "uniform" else min(MAX_BINS, int(span) + 1)
        edges = [axis.low + span * i / n for i in range(n + 1)]
        labels = tuple(f"{edges[i]:.3g}–{edges[i + 1]:.3g}" for i in range(n))
        centres = tuple((edges[i] + edges[i + 1]) / 2 for i in range(n))

        def binned(row: Row) -> int | None:
            v = _axis_value(row, key)
            if not isinstance(v, int | float):
                return None
            return min(int((v - axis.low) / span * n), n - 1) if span > 0 else 0

        return Levels(axis, labels, centres, binned)
    cells = [tuple(rowcols.cell(v) for v in p) for p in axis.points]
    where = {c: i for i, c in enumerate(cells)}
    texts = [" / ".join(_fmt(v) for v in c) for c in cells]
    labels = tuple(t if len(t) <= MAX_LABEL else f"#{i}" for i, t in enumerate(texts))
    legend = tuple((lab, t) for lab, t in zip(labels, texts, strict=True) if lab != t)
    numbers = tuple(float(c[0]) for c in cells) if axis.numeric else None

    def exact(row: Row) -> int | None:
        return where.get(tuple(_axis_value(row, k) for k in axis.keys))

    return Levels(axis, labels, numbers, exact, legend)


def _dimensions(spec: CampaignSpec) -> list[Levels]:
    """The axes that are dimensions of the report (not the seed, more than one level)."""
    out = []
    for a in spec.axes:
        if a.keys == (SEED_KEY,):
            continue
        lv = levels(a)
        if len(lv.labels) > 1:
            out.append(lv)
    return out


def _metric(row: Row, key: str) -> float | None:
    v = row.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in text).strip("_")


# --- the figures ---------------------------------------------------------------------------


def heat_map(rows: Sequence[Row], a: Levels, b: Levels, path: Path) -> Path:
    """The share of runs that passed, over the levels of two axes (the others pooled); an
    axis of many levels (a catalogue axis) goes down the figure."""
    long_axis = len(a.labels) > MAX_COLUMNS and len(a.labels) > len(b.labels)
    if long_axis:
        a, b = b, a  # down the figure, read from the top as a table is
    passed = np.zeros((len(b.labels), len(a.labels)))
    total = np.zeros_like(passed)
    for r in rows:
        i, j = b.index(r), a.index(r)
        if i is None or j is None:
            continue
        total[i, j] += 1
        passed[i, j] += outcome(r) == "passed"
    share = np.divide(passed, total, out=np.full_like(passed, np.nan), where=total > 0)
    row_in = CELL_IN[2] if len(b.labels) > MAX_COLUMNS else CELL_IN[1]
    fig, ax = plt.subplots(figsize=(2.4 + CELL_IN[0] * len(a.labels), 1.2 + row_in * len(b.labels)))
    origin: Literal["upper", "lower"] = "upper" if long_axis else "lower"
    image = ax.imshow(share, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto", origin=origin)
    for i in range(len(b.labels)):
        for j in range(len(a.labels)):
            if total[i, j]:
                ax.text(j, i, f"{int(passed[i, j])}/{int(total[i, j])}", ha="center",
                        va="center", fontsize=8)  # fmt: skip
    ax.set_xticks(range(len(a.labels)), a.labels, rotation=30, ha="right")
    ax.set_yticks(range(len(b.labels)), b.labels)
    ax.set_xlabel(a.axis.label)
    ax.set_ylabel(b.axis.label)
    ax.set_title("runs passed (all criteria)")
    fig.colorbar(image, ax=ax, label="share passed")
    return _save(fig, path)


def _groups(spec: CampaignSpec) -> tuple[Levels | None, list[str]]:
    for a in spec.axes:
        if a.keys == (CONTROLLER_KEY,) and len(a.points) > 1:
            lv = levels(a)
            return lv, list(lv.labels)
    return None, ["all runs"]


def distributions(rows: Sequence[Row], spec: CampaignSpec, path: Path) -> Path:
    """A histogram of each report metric (one colour per controller, if one is varied)."""
    group, names = _groups(spec)
    n = len(spec.metrics)
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.2 * n), squeeze=False)
    for ax, metric in zip(axes[:, 0], spec.metrics, strict=True):
        values = [v for r in rows if (v := _metric(r, metric)) is not None]
        if not values:
            ax.set_title(f"{metric}: no value")
            continue
        positive = [v for v in values if v > 0]
        log = len(positive) == len(values) and max(values) / min(positive) > 100
        bins: Any = (
            np.geomspace(min(values), max(values), 30)
            if log
            else np.linspace(min(values), max(values) or 1, 30)
        )
        for g, name in enumerate(names):
            vs = [
                v
                for r in rows
                if (group is None or group.index(r) == g) and (v := _metric(r, metric)) is not None
            ]
            if vs:
                ax.hist(vs, bins=bins, alpha=0.6, label=f"{name} ({len(vs)})")
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(metric)
        ax.set_ylabel("runs")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    return _save(fig, path)


def _stats(values: Sequence[float]) -> tuple[float, float, float] | None:
    if not values:
        return None
    arr = np.asarray(values)
    return float(np.median(arr)), float(arr.min()), float(arr.max())


def along(
    rows: Sequence[Row], lv: Levels, metric: str, keep: Callable[[Row], bool]
) -> list[tuple[float, float, float] | None]:
    """(median, min, max) of ``metric`` at each level of ``lv`` over the rows ``keep`` takes."""
    buckets: dict[int, list[float]] = defaultdict(list)
    for r in rows:
        i = lv.index(r)
        v = _metric(r, metric)
        if i is not None and v is not None and keep(r):
            buckets[i].append(v)
    return [_stats(buckets.get(i, [])) for i in range(len(lv.labels))]


def side_by_side(
    rows: Sequence[Row], spec: CampaignSpec, group: Levels, x: Levels, path: Path
) -> Path:
    """Each controller's median (band: min to max) of every metric along the axis ``x``."""
    n = len(spec.metrics)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.2), squeeze=False)
    xs = np.asarray(x.numbers if x.numbers is not None else range(len(x.labels)), dtype=float)
    for ax, metric in zip(axes[0], spec.metrics, strict=True):
        for g, name in enumerate(group.labels):
            stats = along(rows, x, metric, lambda r, g=g: group.index(r) == g)  # type: ignore[misc]
            pts = [(xv, s) for xv, s in zip(xs, stats, strict=True) if s is not None]
            if not pts:
                continue
            px = [p[0] for p in pts]
            ax.plot(px, [p[1][0] for p in pts], "o-", label=name)
            ax.fill_between(px, [p[1][1] for p in pts], [p[1][2] for p in pts], alpha=0.2)
        values = [v for r in rows if (v := _metric(r, metric)) is not None and v > 0]
        if values and max(values) / min(values) > 100:
            ax.set_yscale("log")
        ax.set_xlabel(x.axis.label)
        ax.set_title(metric, fontsize=9)
        ax.grid(alpha=0.3)
        if x.numbers is None:
            ax.set_xticks(xs, x.labels, rotation=30, ha="right")
    if axes[0][0].get_legend_handles_labels()[0]:
        axes[0][0].legend(fontsize=8)
    return _save(fig, path)


# --- the claims ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Verdict:
    """One claim checked: holds (True), does not (False) or cannot be told (None)."""

    expectation: Expectation
    holds: bool | None
    medians: list[tuple[str, float]]
    detail: str


def check(e: Expectation, spec: CampaignSpec, rows: Sequence[Row]) -> Verdict:
    """Compare the metric's medians along the claim's axis with the claimed shape."""
    axis = next(a for a in spec.axes if a.keys == (e.along,))
    lv = levels(axis)
    cond = e.where

    def keep(r: Row) -> bool:
        return r.get("status") == "ok" and (cond is None or cond.evaluate(r) is True)

    stats = along(rows, lv, e.metric, keep)
    medians = [(lab, s[0]) for lab, s in zip(lv.labels, stats, strict=True) if s is not None]
    if len(medians) < 2:
        return Verdict(e, None, medians, "fewer than two levels have runs")
    values = [m for _, m in medians]
    first, last = values[0], values[-1]
    lo, hi = min(values), max(values)
    if e.shape == "flat":
        tests = []
        if e.spread is not None:
            tests.append(
                (hi - lo <= e.spread, f"medians span {hi - lo:.3g} (allowed {e.spread:g})")
            )
        r = hi / lo if lo > 0 else math.inf
        allowed = f" (allowed {e.ratio:g})" if e.ratio is not None else ""
        tests.append((e.ratio is None or r <= e.ratio, f"largest/smallest median {r:.3g}{allowed}"))
        return Verdict(e, all(t for t, _ in tests), medians, "; ".join(d for _, d in tests))
    factor = e.factor if e.factor is not None else 1.0
    change = last / first if first > 0 else math.inf
    if e.shape == "grows":
        ok = change >= factor
        return Verdict(e, ok, medians, f"last/first median {change:.3g} (claimed ≥ {factor:g})")
    ok = change <= 1.0 / factor
    return Verdict(e, ok, medians, f"last/first median {change:.3g} (claimed ≤ {1 / factor:.3g})")


# --- report.md -----------------------------------------------------------------------------


def _failed_criteria(row: Row, spec: CampaignSpec) -> str:
    names = [c.name for c in spec.criteria if row.get(f"{rowcols.PASS_PREFIX}{c.name}") is not True]
    return ", ".join(names)


def _axes_text(row: Row, spec: CampaignSpec) -> str:
    return ", ".join(f"{k} = {_fmt(_axis_value(row, k))}" for k in spec.axis_keys())


def _table(header: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return lines


def _num(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.4g}"


def _criteria_section(spec: CampaignSpec, rows: Sequence[Row]) -> list[str]:
    if not spec.criteria:
        return []
    body = []
    for c in spec.criteria:
        col = f"{rowcols.PASS_PREFIX}{c.name}"
        judged = ("ok", "error") if c.judges_errors else ("ok",)
        n = Counter(r.get(col) for r in rows if r.get("status") in judged)
        text = c.text if c.judges_errors else f"`{c.text}`"
        body.append([c.name, text, str(n[True]), str(n[False]), str(n[None])])
    header = ("criterion", "expression", "pass", "fail", "unknown")
    return ["## Criteria", "", *_table(header, body), ""]


def _claims_section(spec: CampaignSpec, rows: Sequence[Row]) -> list[str]:
    if not spec.expectations:
        return []
    md = ["## Claims", ""]
    for e in spec.expectations:
        v = check(e, spec, rows)
        word = {True: "**holds**", False: "**does not hold**", None: "**cannot tell**"}[v.holds]
        where = f" (rows where `{e.where.text}`)" if e.where is not None else ""
        md.append(f"- {e.claim}: {word} — {e.metric} along {e.along}{where}: {v.detail}.")
        md.append("  Medians: " + ", ".join(f"{lab}: {m:.4g}" for lab, m in v.medians) + ".")
    return [*md, ""]


def _faults_section(spec: CampaignSpec, rows: Sequence[Row]) -> list[str]:
    """The faults × start time table of a catalogue axis: runs as documented per cell."""
    axis = spec.catalogue_axis()
    starts = next((a for a in spec.axes if a.keys == (fault_axis.START_KEY,)), None)
    if axis is None or starts is None:
        return []
    col = f"{rowcols.PASS_PREFIX}{fault_axis.CRITERION}"
    cells: dict[tuple[str, float], list[Row]] = defaultdict(list)
    for r in rows:
        key = (str(_axis_value(r, fault_axis.FAULT_KEY)), _axis_value(r, fault_axis.START_KEY))
        cells[key].append(r)
    times = [float(p[0]) for p in starts.points]  # type: ignore[arg-type]
    body, good, entries_good, misses = [], 0, 0, []
    for (name,) in axis.points:
        line = [f"`{name}`", fault_axis.documented(str(name))]
        all_good = True
        for t in times:
            runs = cells.get((str(name), t), [])
            ok = [r for r in runs if r.get(col) is True]
            good += len(ok)
            all_good = all_good and bool(runs) and len(ok) == len(runs)
            text = f"{len(ok)}/{len(runs)}" if runs else "—"
            if runs and len(ok) < len(runs):
                text = f"**{text}**"
                seen = sorted({fault_axis.observed(r) for r in runs if r.get(col) is not True})
                misses.append(f"- `{name}` at {t:g} s: " + "; ".join(seen))
            line.append(text)
        entries_good += all_good
        body.append(line)
    header = ("fault", "documented", *(f"start {t:g} s" for t in times))
    md = [
        "## Faults × start time",
        "",
        f"Runs that reacted as the catalogue documents (the rule of `tasr-fil faults`), per "
        f"entry and start, over the other axes: {good} of {len(rows)} runs; "
        f"{entries_good} of {len(axis.points)} entries as documented in every run.",
        "",
        *_table(header, body),
        "",
    ]
    if misses:
        md += ["What the firmware did where it did not react as documented:", "", *misses, ""]
    return md


def _pass_section(
    dims: list[Levels], rows: Sequence[Row], out: Path
) -> tuple[list[str], list[Path]]:
    if not dims:
        return [], []
    if len(dims) == 1:
        name = f"fig_pass_{_slug(dims[0].axis.label)}.png"
        fig = heat_map(rows, dims[0], _single(), out / name)
        md = ["## Pass/fail along the axis", "", f"![{dims[0].axis.label}]({name})", ""]
        return md + _legends(dims), [fig]
    md, figs = ["## Pass/fail over pairs of axes", ""], []
    for i, a in enumerate(dims):
        for b in dims[i + 1 :]:
            name = f"fig_pass_{_slug(a.axis.label)}__{_slug(b.axis.label)}.png"
            figs.append(heat_map(rows, a, b, out / name))
            md += [f"![{a.axis.label} × {b.axis.label}]({name})", ""]
    return md + _legends(dims), figs


def _legends(dims: list[Levels]) -> list[str]:
    """What the #n labels of long axis values stand for."""
    md: list[str] = []
    for lv in dims:
        if lv.legend:
            body = [[lab, f"`{text}`"] for lab, text in lv.legend]
            md += [f"Values of {lv.axis.label}:", "", *_table(("label", "value"), body), ""]
    return md


def _controllers_section(
    spec: CampaignSpec, dims: list[Levels], rows: Sequence[Row], out: Path
) -> tuple[list[str], list[Path]]:
    group, _ = _groups(spec)
    if group is None:
        return [], []
    md, figs = ["## Controllers side by side", ""], []
    metric = spec.metrics[0]
    for x in dims:
        if x.axis is group.axis:
            continue
        name = f"fig_controllers_{_slug(x.axis.label)}.png"
        figs.append(side_by_side(rows, spec, group, x, out / name))
        body = []
        for g, gname in enumerate(group.labels):
            stats = along(rows, x, metric, lambda r, g=g: group.index(r) == g)  # type: ignore[misc]
            body.append([gname, *(_num(s[0] if s else None) for s in stats)])
        md += [f"![controllers along {x.axis.label}]({name})", ""]
        md += [f"Median {metric} along {x.axis.label}:", ""]
        md += [*_table((CONTROLLER_KEY, *x.labels), body), ""]
    return md, figs


def _distribution_section(
    spec: CampaignSpec, rows: Sequence[Row], out: Path
) -> tuple[list[str], Path]:
    group, names = _groups(spec)
    fig = distributions(rows, spec, out / "fig_metrics.png")
    body = []
    for metric in spec.metrics:
        for g, gname in enumerate(names):
            values = [
                m
                for r in rows
                if (group is None or group.index(r) == g) and (m := _metric(r, metric)) is not None
            ]
            if values:
                q = np.percentile(values, [5, 50, 95])
                cells = [f"{x:.4g}" for x in (*q, max(values))]
                body.append([metric, gname, str(len(values)), *cells])
    header = ("metric", "runs", "n", "p5", "median", "p95", "max")
    md = ["## Metric distributions", "", f"![distributions]({fig.name})", "", *_table(header, body)]
    return [*md, ""], fig


def write(spec: CampaignSpec, rows: Sequence[Row], out: Path, rerun_dir: str) -> list[Path]:
    """Write report.md and its figures into ``out``; return the paths written (report first)."""
    counts = Counter(outcome(r) for r in rows)
    md = [f"# Campaign {spec.name}", ""]
    if spec.description:
        md += [spec.description, ""]
    md += [
        f"Base scenario `{spec.base}`; {len(rows)} runs in the table: {counts['passed']} passed, "
        f"{counts['failed']} failed, {counts['error']} errors, {counts['lost']} lost.",
        "",
    ]
    walls = [w for r in rows if isinstance(w := r.get("wall_s"), float)]
    if walls:
        md += [
            f"Wall time of one run: median {np.median(walls):.2f} s, max {max(walls):.2f} s.",
            "",
        ]
    md += _criteria_section(spec, rows)
    md += _claims_section(spec, rows)
    md += _faults_section(spec, rows)
    dims = _dimensions(spec)
    pass_md, figs = _pass_section(dims, rows, out)
    ctl_md, ctl_figs = _controllers_section(spec, dims, rows, out)
    dist_md, dist_fig = _distribution_section(spec, rows, out)
    md += [*pass_md, *ctl_md, *dist_md, *_worst(spec, rows, rerun_dir), *_errors(rows)]
    path = out / "report.md"
    path.write_text("\n".join(md).rstrip() + "\n", encoding="utf-8")
    return [path, *figs, *ctl_figs, dist_fig]


def _single() -> Levels:
    """A one-level axis (a heat map of one axis is a strip)."""
    return Levels(Axis(("",), "values", (("",),)), ("",), None, lambda r: 0)


def _worst(spec: CampaignSpec, rows: Sequence[Row], rerun_dir: str) -> list[str]:
    metric = spec.metrics[0]
    bad = [r for r in rows if outcome(r) != "passed"]
    if not bad:
        return ["## Worst runs", "", "Every run passed.", ""]

    def badness(r: Row) -> tuple[int, float]:
        v = _metric(r, metric)
        return (0 if r.get("status") != "ok" else 1, -(v if v is not None else math.inf))

    body = []
    for r in sorted(bad, key=badness)[:WORST]:
        n = int(r["row"])
        body.append(
            [
                str(n),
                _axes_text(r, spec),
                outcome(r),
                _failed_criteria(r, spec) if r.get("status") == "ok" else str(r.get("error")),
                _num(_metric(r, metric)),
                f"`tasr-fil campaign rerun {rerun_dir} {n}`",
            ]
        )
    return [
        f"## Worst runs ({len(bad)} did not pass; by {metric})",
        "",
        *_table(("row", "axes", "outcome", "failed", metric, "rerun"), body),
        "",
    ]


def _errors(rows: Sequence[Row]) -> list[str]:
    errors: dict[str, list[int]] = defaultdict(list)
    for r in rows:
        if r.get("status") in ("error", "lost"):
            errors[str(r.get("error"))].append(int(r["row"]))
    if not errors:
        return []
    body = [
        [f"`{msg}`", str(len(ns)), ", ".join(map(str, ns[:5]))]
        for msg, ns in sorted(errors.items(), key=lambda kv: -len(kv[1]))[:MAX_ERRORS]
    ]
    return ["## Errors", "", *_table(("error", "runs", "rows"), body), ""]
