"""The run figures read as a control engineer needs: chatter as a band under its moving
average, settled limits a start-up spike cannot flatten, legends off the data, titles and
units on every axis (hil_bridge.figures)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from hil_bridge import config, figures
from hil_bridge.modes import inprocess
from hil_bridge.timeseries import FloatArray

pytestmark = pytest.mark.slow  # runs that draw every figure

DT_S = 0.02  # [s] one control tick


def _reference_average(y: FloatArray, n: int) -> FloatArray:
    out = np.full(y.size, np.nan)
    for k in range(y.size):
        w = y[max(0, k - n // 2) : k + n // 2 + 1]
        w = w[np.isfinite(w)]
        if np.isfinite(y[k]) and w.size:
            out[k] = w.mean()
    return out


def test_moving_average_is_the_centred_mean_ignoring_nan() -> None:
    rng = np.random.default_rng(3)
    y = rng.normal(size=300)
    y[[0, 17, 18, 150]] = np.nan
    for n in (1, 5, 25):
        got = figures.moving_average(y, n)
        np.testing.assert_allclose(got, _reference_average(y, n), rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="odd"):
        figures.moving_average(y, 4)


def test_a_quantized_signal_chatters_and_a_smooth_one_does_not() -> None:
    t = np.arange(0.0, 60.0, DT_S)
    window = t >= 20.0
    smooth = 0.3 * np.sin(2 * np.pi * t / 30.0)
    rng = np.random.default_rng(0)
    # a 1 mm LSB on a slow ramp, with a tick-to-tick dither of one LSB
    quantized = np.round((-0.1 * t + rng.normal(0.0, 1e-3, t.size)) / 1e-3) * 1e-3
    assert not figures.chatters(smooth, window)
    assert figures.chatters(smooth + rng.normal(0.0, 0.05, t.size), window)
    assert figures.chatters(np.diff(quantized, prepend=quantized[0]) / DT_S, window)


@cache
def _series(controller: str = "tds-leso-bsc") -> dict[str, FloatArray]:
    # 30 s of the spiral with the wire's 1 mm depth LSB: the heave channel chatters
    cfg = config.load("spiral").with_overrides(
        ("mode=inprocess", "duration_s=30", f"controller={controller}",
         "sensors.depth_quantization_m=0.001")
    )  # fmt: skip
    ts = inprocess.run(cfg).series
    return {name: ts.col(name).copy() for name in ts.index}


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """The figures the public functions build, kept open instead of written."""
    kept: list[Figure] = []

    def keep(fig: Figure, path: Path) -> Path:
        fig.canvas.draw()
        kept.append(fig)
        return path

    monkeypatch.setattr(figures, "_save", keep)
    return kept


def _overlaps(fig: Figure) -> list[str]:
    """Axes that a legend of ``fig`` covers."""
    out = []
    for leg in fig.legends:
        box = leg.get_window_extent()
        out += [ax.get_ylabel() for ax in fig.axes if box.overlaps(ax.get_window_extent())]
    return out


def test_controls_draw_the_heave_band_and_settled_limits(drawn: list[Figure]) -> None:
    s = _series()
    figures.controls(s, Path("c.png"), "spiral: tds-leso-bsc, inprocess, β = 1")
    (fig,) = drawn
    assert _overlaps(fig) == []
    axes = fig.axes
    assert len(axes) == 6  # three channels, whole run and settled
    assert all(ax.get_ylabel().endswith(("[N]", "[N·m]")) for ax in axes)
    assert "spiral: tds-leso-bsc" in fig.get_suptitle() and "one tick later" in fig.get_suptitle()
    tau_w_settled = axes[3]  # row τw, settled column
    assert "settled" in axes[1].get_title() and "percentile" in axes[1].get_title()
    bands = [ln for ln in tau_w_settled.get_lines() if ln.get_alpha() == figures.RAW_ALPHA]
    assert bands, "the chattering τw is drawn as a band under its mean"
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(f"{figures.SMOOTH_TICKS}-tick centred mean" in lab for lab in labels)
    # the start-up spike of τu sets the whole-run limits, not the settled ones
    tau_u = s["tau_u"]
    lo, hi = axes[1].get_ylim()
    settled = tau_u[s["t_s"] >= 20.0]
    assert hi < float(np.max(np.abs(tau_u))) / 2
    assert lo <= settled.min() and settled.max() <= hi
    assert axes[0].get_ylim()[1] >= float(np.max(tau_u))


def test_errors_settled_column_is_in_mm_and_mrad(drawn: list[Figure]) -> None:
    s = _series()
    figures.errors({"a": s, "b": s}, Path("e.png"), "spiral")
    (fig,) = drawn
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["x_e [m]", "x_e [mm]", "y_e [m]", "y_e [mm]", "z_e [m]", "z_e [mm]",
                      "θ_e [rad]", "θ_e [mrad]"]  # fmt: skip
    assert _overlaps(fig) == []
    x_settled = 1000.0 * s["x_e"][s["t_s"] >= 20.0]
    lo, hi = fig.axes[1].get_ylim()
    assert lo <= np.percentile(x_settled, 1) and np.percentile(x_settled, 99) <= hi
    assert hi - lo < 20.0 * (np.ptp(x_settled) + 1e-9)


def test_leso_of_a_law_without_one_draws_the_truth_and_says_so(drawn: list[Figure]) -> None:
    figures.leso(_series("bsc"), Path("l.png"), "spiral: bsc")
    figures.leso(_series(), Path("l.png"), "spiral: tds-leso-bsc")
    bsc, tds = drawn
    assert "no LESO" in bsc.get_suptitle() and "no LESO" not in tds.get_suptitle()
    assert all(len(ax.get_lines()) <= 2 for ax in bsc.axes)  # truth (band + mean) only
    assert any(len(ax.get_lines()) >= 2 for ax in tds.axes)


def test_run_figures_writes_every_png(tmp_path: Path) -> None:
    s = _series()
    t = s["t_s"]
    demand = {"t_s": t}
    for c in "uwr":
        demand |= {f"tau_{c}": s[f"tau_{c}"], f"tau_{c}_alloc": s[f"tau_{c}_act"],
                   f"cap_{c}": np.full(t.size, 1.9), f"dist_{c}": s[f"tau_{c}"]}  # fmt: skip
    paths = figures.run_figures(s, tmp_path, "spiral", DT_S, settle_s=20.0, demand=demand)
    names = [p.name for p in paths]
    assert names == ["fig_trajectory.png", "fig_errors.png", "fig_controls.png",
                     "fig_leso.png", "fig_td.png", "fig_demand_capacity.png"]  # fmt: skip
    assert all(p.stat().st_size > 20_000 for p in paths)
    assert len(figures.run_figures(s, tmp_path, "spiral", DT_S)) == 5  # no demand, no figure


def test_a_short_run_has_no_settled_column(drawn: list[Figure]) -> None:
    s = {k: v[: int(5.0 / DT_S)] for k, v in _series().items()}
    figures.td(s, Path("t.png"), "spiral", DT_S, settle_s=20.0)
    (fig,) = drawn
    assert len(fig.axes) == 2 and all("settled" not in ax.get_title() for ax in fig.axes)
    assert fig.axes[-1].get_xlabel() == "t [s]" and _overlaps(fig) == []
