"""PNG figures of a run, after the paper's Figs. 10-14 and the comparisons of Figs. 15 and 17.

Drawn for a reader who wants to see what the loop did, tick by tick:

- **Two columns.** The whole run (the start-up transient at its true size), and the settled
  window t ≥ ``settle_s`` whose y-limits come from the 0.5-99.5th percentiles of what it
  draws (plus a margin), so that a start-up spike cannot flatten the rest; the column's
  title says so. The errors' settled column is in mm and mrad.
- **Chatter.** A signal whose tick-to-tick roughness is large against its own spread in the
  settled window (the heave command and the heave LESO states on a quantized depth, a
  backward difference) is drawn twice: every tick as a light thin line (the band), and its
  centred moving average over :data:`SMOOTH_TICKS` ticks on top, the number in the legend.
  The average is a plotting aid only; nothing computed here is fed back.
- **Legends** sit below the panels, never over data; the figure's title names the scenario,
  the controller, the firmware, the actuators, the mode and β.

Matplotlib's Agg backend, whole arrays per line (no per-point loops).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
import numpy.typing as npt

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from hil_bridge.metrics import central_difference
from hil_bridge.timeseries import FloatArray

Series = Mapping[str, FloatArray]
BoolArray = npt.NDArray[np.bool_]  # a window of ticks
DPI = 110  # [dot/in]
SMOOTH_TICKS = 25  # [ticks] centred moving-average window of a chattering signal (0.5 s)
CHATTER_RATIO = 0.01  # chatter: the tick-to-tick roughness over 1 % of the spread
PERCENTILES = (0.5, 99.5)  # [%] the settled column's y-limits
MARGIN = 0.08  # the settled column's y-limits widened by 8 % of their span on each side
DEFAULT_SETTLE_S = 20.0  # [s] the scenarios' settled window (t ≥ 20 s)
RAW_ALPHA = 0.3  # the every-tick band under a moving average
TRUTH = "k"  # plant truth is black in every figure


@dataclass(frozen=True, slots=True)
class Line:
    """One signal of a panel: its values per tick, its legend label and style."""

    y: FloatArray
    label: str
    color: str
    ls: str = "-"
    lw: float = 1.0
    sparse: bool = False  # NaN but on a few ticks: dots as well, never averaged


def moving_average(y: FloatArray, n: int) -> FloatArray:
    """Centred moving average over ``n`` ticks (odd), NaN ignored, the window shortened at
    the ends; NaN where ``y`` is NaN. A plotting aid: O(len(y)) by cumulative sums."""
    if n < 1 or n % 2 == 0:
        raise ValueError(f"moving-average window {n}: must be a positive odd number of ticks")
    y = np.asarray(y, dtype=float)
    finite = np.isfinite(y)
    sums = np.concatenate(([0.0], np.cumsum(np.where(finite, y, 0.0))))
    counts = np.concatenate(([0], np.cumsum(finite)))
    k = np.arange(y.size)
    lo = np.clip(k - n // 2, 0, y.size)
    hi = np.clip(k + n // 2 + 1, 0, y.size)
    c = counts[hi] - counts[lo]
    out = np.full(y.size, np.nan)
    np.divide(sums[hi] - sums[lo], c, out=out, where=c > 0)
    out[~finite] = np.nan
    return out


def chatters(y: FloatArray, window: BoolArray) -> bool:
    """Whether ``y`` chatters over the ticks selected by ``window`` (a boolean mask): the
    upper quartile of its tick-to-tick second difference |y[k+1] − 2 y[k] + y[k−1]|
    exceeds :data:`CHATTER_RATIO` of its 0.5-99.5th-percentile spread there. A quartile,
    so that the few sharp ticks of a transient (a corner of the raster) do not count."""
    y = np.asarray(y, dtype=float)[window]
    y = y[np.isfinite(y)]
    if y.size < 2 * SMOOTH_TICKS:
        return False
    lo, hi = np.percentile(y, PERCENTILES)
    rough = float(np.percentile(np.abs(np.diff(y, 2)), 75.0))
    return rough > 0.0 and rough > CHATTER_RATIO * float(hi - lo)


def _draw(ax: Axes, t: FloatArray, line: Line, smooth: bool, scale: float = 1.0) -> None:
    """One signal: a plain line, or the every-tick band with its moving average on top."""
    y = line.y * scale
    if line.sparse:  # an isolated tick between NaNs draws no segment: a dot shows it
        ax.plot(t, y, color=line.color, ls=line.ls, lw=line.lw, marker=".", ms=3,
                label=line.label)  # fmt: skip
        return
    if not smooth:
        ax.plot(t, y, color=line.color, ls=line.ls, lw=line.lw, label=line.label)
        return
    ax.plot(t, y, color=line.color, lw=0.5, alpha=RAW_ALPHA, label="_every tick")
    ax.plot(t, moving_average(y, SMOOTH_TICKS), color=line.color, ls=line.ls, lw=line.lw + 0.3,
            label=line.label)  # fmt: skip


def _robust_ylim(ax: Axes, ys: Sequence[FloatArray], mask: BoolArray) -> None:
    """Y-limits from the 0.5-99.5th percentiles of what the window draws, plus a margin."""
    vals = np.concatenate([np.asarray(y, dtype=float)[mask] for y in ys]) if ys else np.empty(0)
    vals = vals[np.isfinite(vals)]
    if not vals.size:
        return
    lo, hi = (float(v) for v in np.percentile(vals, PERCENTILES))
    span = hi - lo
    if span <= 0.0:
        span = max(abs(hi), 1e-9)  # a constant: centre it
    ax.set_ylim(lo - MARGIN * span, hi + MARGIN * span)


def _columns(t: FloatArray, settle_s: float) -> list[tuple[str, BoolArray]]:
    """The time windows drawn side by side: the whole run, and the settled window when the
    run reaches into it (with at least one moving-average window of ticks)."""
    whole = np.ones(t.size, dtype=bool)
    cols = [("whole run", whole)]
    settled = t >= settle_s - 1e-9
    if settled.sum() >= 2 * SMOOTH_TICKS:
        lo, hi = PERCENTILES
        cols.append((f"settled, t ≥ {settle_s:g} s (y: {lo:g}-{hi:g}th percentile)", settled))
    return cols


@dataclass(frozen=True, slots=True)
class Panel:
    """One row of a time-series figure: its lines and the y label per column."""

    lines: Sequence[Line]
    ylabel: str
    settled_ylabel: str | None = None  # the settled column's label (its units), else ylabel
    settled_scale: float = 1.0  # the settled column's values × this (m → mm, rad → mrad)


def _time_figure(
    t: FloatArray, panels: Sequence[Panel], title: str, settle_s: float, width: float = 6.0
) -> Figure:
    """Rows of panels, one column per time window (:func:`_columns`), legend below."""
    cols = _columns(t, settle_s)
    fig = plt.figure(figsize=(width * len(cols), 1.0 + 2.1 * len(panels)))
    axes = fig.subplots(len(panels), len(cols), sharex="col", squeeze=False)
    settled_window = cols[-1][1] if len(cols) > 1 else np.ones(t.size, dtype=bool)
    any_smooth = False
    for i, panel in enumerate(panels):
        smooth = [not line.sparse and chatters(line.y, settled_window) for line in panel.lines]
        any_smooth = any_smooth or any(smooth)
        for j, (name, mask) in enumerate(cols):
            ax = axes[i][j]
            scale = panel.settled_scale if j else 1.0
            for line, sm in zip(panel.lines, smooth, strict=True):
                _draw(ax, t, line, sm, scale)
            ax.set_ylabel(panel.settled_ylabel if j and panel.settled_ylabel else panel.ylabel)
            ax.grid(alpha=0.3)
            if j:
                ax.set_xlim(float(t[mask][0]), float(t[mask][-1]))
                _robust_ylim(ax, [line.y * scale for line in panel.lines], mask)
            if i == 0:
                ax.set_title(name, fontsize=10)
        axes[-1][0].set_xlabel("t [s]")
        axes[-1][-1].set_xlabel("t [s]")
    rows = _legend(fig, axes.ravel(), key=smooth_key(t) if any_smooth else None)
    _arrange(fig, rows, title)
    return fig


def smooth_key(t: FloatArray) -> str:
    """The legend's entry for a chattering signal's band and its moving average."""
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    mean = f"{SMOOTH_TICKS}-tick centred mean ({SMOOTH_TICKS * dt:.2g} s)"
    return f"light band: every tick; line on it: {mean}"


def _legend(fig: Figure, axes: Iterable[Axes], ncol: int = 3, key: str | None = None) -> int:
    """One legend for the figure, below its panels, each label once (``key``: the entry
    that explains the chattering signals' bands); the number of its rows."""
    seen: dict[str, Artist] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    if key is not None:
        seen[key] = Line2D([], [], color="0.4", lw=6, alpha=RAW_ALPHA)
    if not seen:
        return 0
    # as many columns as fit the figure's width (an 8-point character is about 0.065 in)
    widest = max(len(label) for label in seen) * 0.065 + 0.6  # [in] with the handle
    cols = min(ncol, len(seen), max(1, int(fig.get_figwidth() // widest)))
    if fig.get_layout_engine() is not None:  # the 3D figure: its layout engine places it
        fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncol=cols,
                   fontsize=8, frameon=False)  # fmt: skip
    else:
        fig.legend(list(seen.values()), list(seen), loc="lower center", ncol=cols, fontsize=8,
                   frameon=False, bbox_to_anchor=(0.5, 0.0))  # fmt: skip
    return -(-len(seen) // cols)


# Margins of the panel grids [in]: fixed, as a layout engine costs more than the drawing.
LEFT_IN, RIGHT_IN, GAP_IN, ROW_GAP_IN = 0.85, 0.2, 0.9, 0.3  # y labels, column and row gaps
XLABEL_IN, LEGEND_ROW_IN, TITLE_LINE_IN = 0.55, 0.19, 0.24  # x labels; legend, title lines


def _arrange(fig: Figure, legend_rows: int, title: str) -> None:
    """Place the figure's title at its top and the panel grid under it: tick labels and
    axis labels, the column titles, the title's lines above and the legend's rows below
    stay clear of the axes."""
    w, h = fig.get_figwidth(), fig.get_figheight()
    spec = fig.axes[0].get_subplotspec()
    rows, cols = spec.get_gridspec().get_geometry() if spec is not None else (1, 1)
    axes_w = (w - LEFT_IN - RIGHT_IN - GAP_IN * (cols - 1)) / cols
    fig.suptitle(title, fontsize=11, y=1.0 - 0.1 / h, va="top")
    top = 0.1 + TITLE_LINE_IN * (title.count("\n") + 1) + 0.35  # [in] column titles under it
    bottom = XLABEL_IN + LEGEND_ROW_IN * legend_rows + 0.05
    axes_h = (h - top - bottom - ROW_GAP_IN * (rows - 1)) / rows
    fig.subplots_adjust(
        left=LEFT_IN / w, right=1.0 - RIGHT_IN / w, top=1.0 - top / h, bottom=bottom / h,
        wspace=GAP_IN / axes_w, hspace=ROW_GAP_IN / axes_h,
    )  # fmt: skip


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _colors(n: int) -> list[str]:
    return [f"C{i % 10}" for i in range(n)]


def trajectory_3d(runs: Mapping[str, Series], path: Path, title: str) -> Path:
    """3D trajectory of one or more runs against the reference (Figs. 10, 15, 17), the
    start of each marked; x and y to the same scale."""
    fig = plt.figure(figsize=(7.5, 7), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    first = next(iter(runs.values()))
    ax.plot(first["x_r"], first["y_r"], first["z_r"], "k--", lw=1.2, label="reference")
    for (label, s), color in zip(runs.items(), _colors(len(runs)), strict=True):
        ax.plot(s["x"], s["y"], s["z"], color=color, lw=1.0, label=label)
        ax.scatter(s["x"][:1], s["y"][:1], s["z"][:1], color=color, marker="o", s=20)
    ax.scatter(first["x_r"][:1], first["y_r"][:1], first["z_r"][:1], color="k", marker="x", s=30)
    xs = np.concatenate([first["x_r"], *(s["x"] for s in runs.values())])
    ys = np.concatenate([first["y_r"], *(s["y"] for s in runs.values())])
    zs = np.concatenate([first["z_r"], *(s["z"] for s in runs.values())])
    spans = [float(np.nanmax(v) - np.nanmin(v)) or 1.0 for v in (xs, ys, zs)]
    horizontal = max(spans[0], spans[1])
    ax.set_box_aspect((spans[0] / horizontal, spans[1] / horizontal, 1.0))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    fig.suptitle(f"{title}\n(o: start of each run, x: start of the reference)", fontsize=10)
    _legend(fig, [ax], ncol=2)
    return _save(fig, path)


def errors(
    runs: Mapping[str, Series], path: Path, title: str, *, settle_s: float = DEFAULT_SETTLE_S
) -> Path:
    """Body-frame errors x_e, y_e, z_e, θ_e (Eq. 15) against time (Figs. 11, 16, 18); the
    settled column in mm and mrad."""
    colors = _colors(len(runs))
    names = (
        ("x_e", "x_e", "m", "mm"),
        ("y_e", "y_e", "m", "mm"),
        ("z_e", "z_e", "m", "mm"),
        ("theta_e", "θ_e", "rad", "mrad"),
    )
    panels = [
        Panel(
            [Line(s[col], label, c) for (label, s), c in zip(runs.items(), colors, strict=True)],
            f"{sym} [{unit}]",
            f"{sym} [{small}]",
            1000.0,
        )
        for col, sym, unit, small in names
    ]
    t = next(iter(runs.values()))["t_s"]
    return _save(_time_figure(t, panels, title, settle_s), path)


def _lagged_copy(a: FloatArray, b: FloatArray) -> bool:
    """``a`` is ``b`` on the same tick or one tick later (to 0.1 % of b's peak): the ideal
    actuators' τ acting on the plant, which a third line would only hide."""
    tol = 1e-3 * float(np.nanmax(np.abs(b), initial=0.0)) + 1e-9
    return any(
        float(np.nanmax(np.abs(a[lag:] - b[: b.size - lag]), initial=0.0)) <= tol for lag in (0, 1)
    )


def controls(s: Series, path: Path, title: str, *, settle_s: float = DEFAULT_SETTLE_S) -> Path:
    """Control inputs τu, τw, τr (Fig. 12): the bounded τ the firmware applies, the command
    on the ticks the bound cut it, and the τ acting on the plant where it is not simply the
    bounded one (the full chain's B(γ)F of the jets)."""
    names = (("u", "τu [N]"), ("w", "τw [N]"), ("r", "τr [N·m]"))
    panels = []
    copies = True
    for ch, ylabel in names:
        bounded, cmd, act = s[f"tau_{ch}"], s[f"tau_{ch}_cmd"], s[f"tau_{ch}_act"]
        lines = [Line(bounded, "bounded τ (the firmware's output)", "C0")]
        cut = np.where(np.abs(cmd - bounded) > 1e-9, cmd, np.nan)
        if np.isfinite(cut).any():
            lines.append(
                Line(cut, "command, on the ticks the bound cut it", "C3", lw=0.8, sparse=True)
            )
        if not _lagged_copy(act, bounded):
            copies = False
            lines.append(Line(act, "τ acting on the plant", "C2", ls=":"))
        panels.append(Panel(lines, ylabel))
    if copies:
        title = f"{title}\n(τ acting on the plant: the bounded τ, at most one tick later)"
    return _save(_time_figure(s["t_s"], panels, title, settle_s), path)


def leso(s: Series, path: Path, title: str, *, settle_s: float = DEFAULT_SETTLE_S) -> Path:
    """LESO estimates z2, z3 against the plant's true velocities and lumped disturbances per
    channel (Fig. 13, Eqs. 42-45). A law without a LESO (BSC) draws the truth alone."""
    rows = (
        ("z2u", "u", "u [m/s]"),
        ("z3u", "f_u", "f_u [m/s²]"),
        ("z2r", "r", "r [rad/s]"),
        ("z3r", "f_r", "f_r [rad/s²]"),
        ("z2w", "w", "w [m/s]"),
        ("z3w", "f_w", "f_w [m/s²]"),
    )
    has_leso = any(np.any(np.nan_to_num(s[est]) != 0.0) for est, _, _ in rows)
    panels = []
    for est, true, lab in rows:
        lines = [Line(s[true], "plant truth", TRUTH, lw=1.2)]
        if has_leso:
            lines.append(
                Line(s[est], "LESO estimate (z2: velocity, z3: disturbance)", "C0", ls="--")
            )
        panels.append(Panel(lines, lab))
    if not has_leso:
        title = f"{title}\n(this law has no LESO: the plant's truth only)"
    return _save(_time_figure(s["t_s"], panels, title, settle_s), path)


def td(
    s: Series, path: Path, title: str, dt_s: float, *, settle_s: float = DEFAULT_SETTLE_S
) -> Path:
    """Derivative estimates the inner loop used (TD v2, Eqs. 36-39, or the backward
    difference) against the central difference of u_d, r_d (Fig. 14)."""
    reference = "central difference of the law's u_d, r_d"
    used = "derivative the law used (TD v2, or a backward difference without TDs)"
    panels = []
    for name, unit in (("u_d", "m/s²"), ("r_d", "rad/s²")):
        lines = [
            Line(central_difference(s[name], dt_s), reference, TRUTH, lw=1.2),
            Line(s[f"{name}_dot"], used, "C0", ls="--"),
        ]
        panels.append(Panel(lines, f"d{name}/dt [{unit}]"))
    return _save(_time_figure(s["t_s"], panels, title, settle_s), path)


def demand_capacity(runs: Mapping[str, Series], path: Path, title: str) -> Path:
    """Demand against the actuator chain's capacity per axis, one column per run.

    Each run's series (:func:`hil_bridge.full_chain.demand_from_rows`): ``t_s`` and, for c
    in u, w, r, ``tau_c`` (bounded command), ``tau_c_alloc`` (achieved), ``cap_c``
    (capacity), ``dist_c`` (−f(v_ref)/b: the force tracking the reference takes against the
    lumped disturbance); magnitudes are drawn, as the capacity is one. Ticks whose bounded
    command is over the capacity are shaded; NaN where the law did not run.
    """
    names = (("u", "|τu| [N]"), ("w", "|τw| [N]"), ("r", "|τr| [N·m]"))
    fig = plt.figure(figsize=(max(8.0, 6.0 * len(runs)), 8.5))
    axes = fig.subplots(3, len(runs), sharex=True, squeeze=False)
    any_smooth = False
    for j, (label, s) in enumerate(runs.items()):
        t = s["t_s"]
        everywhere = np.ones(t.size, dtype=bool)
        for i, (c, ylabel) in enumerate(names):
            ax = axes[i][j]
            cmd, got = np.abs(s[f"tau_{c}"]), np.abs(s[f"tau_{c}_alloc"])
            dist, cap = np.abs(s[f"dist_{c}"]), s[f"cap_{c}"]
            over = np.nan_to_num(cmd) > np.nan_to_num(cap, nan=np.inf) + 1e-6
            ax.fill_between(
                t,
                0,
                1,
                where=over,
                color="C3",
                alpha=0.12,
                lw=0,
                transform=ax.get_xaxis_transform(),
                label="bounded command over capacity",
            )
            lines = [
                Line(cmd, "bounded command", "C0", lw=0.8),
                Line(got, "achieved B(γ)F", "C1"),
                Line(dist, "−f(v_ref)/b (tracking against the disturbance)", "C2", ls=":"),
            ]
            for line in lines:
                smooth = chatters(line.y, everywhere)
                any_smooth = any_smooth or smooth
                _draw(ax, t, line, smooth)
            ax.plot(t, cap, "k--", lw=0.9, label="capacity")
            top = np.nanpercentile(np.concatenate([cmd, got, dist, cap]), PERCENTILES[1])
            ax.set_ylim(0.0, (1.0 + MARGIN) * float(max(top, np.nanmax(cap))))
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
        axes[0][j].set_title(label, fontsize=10)
        axes[-1][j].set_xlabel("t [s]")
    key = smooth_key(next(iter(runs.values()))["t_s"]) if any_smooth else None
    rows = _legend(fig, axes.ravel(), ncol=2 if len(runs) == 1 else 3, key=key)
    _arrange(fig, rows, f"{title}\ndemand against capacity (y: 0 to the 99.5th percentile)")
    return _save(fig, path)


def run_figures(
    s: Series,
    out_dir: Path,
    title: str,
    dt_s: float,
    *,
    settle_s: float = DEFAULT_SETTLE_S,
    demand: Series | None = None,
) -> list[Path]:
    """All figures of one run; ``fig_demand_capacity.png`` too when the run has the full
    chain's per-tick demand against capacity (``demand``)."""
    paths = [
        trajectory_3d({"vehicle": s}, out_dir / "fig_trajectory.png", title),
        errors({"vehicle (plant truth)": s}, out_dir / "fig_errors.png", title, settle_s=settle_s),
        controls(s, out_dir / "fig_controls.png", title, settle_s=settle_s),
        leso(s, out_dir / "fig_leso.png", title, settle_s=settle_s),
        td(s, out_dir / "fig_td.png", title, dt_s, settle_s=settle_s),
    ]
    if demand is not None:
        paths.append(
            demand_capacity({"this run": demand}, out_dir / "fig_demand_capacity.png", title)
        )
    return paths
