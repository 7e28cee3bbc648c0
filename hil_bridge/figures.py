"""PNG figures of a run, after the paper's Figs. 10-14 and the comparisons of Figs. 15 and 17."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from hil_bridge.timeseries import FloatArray

Series = Mapping[str, FloatArray]
DPI = 110  # [dot/in]


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def trajectory_3d(runs: Mapping[str, Series], path: Path, title: str) -> Path:
    """3D trajectory of one or more runs against the reference (Figs. 10, 15, 17)."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    first = next(iter(runs.values()))
    ax.plot(first["x_r"], first["y_r"], first["z_r"], "k--", lw=1.2, label="reference")
    for label, s in runs.items():
        ax.plot(s["x"], s["y"], s["z"], lw=1.0, label=label)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title)
    ax.legend(loc="upper left")
    return _save(fig, path)


def errors(runs: Mapping[str, Series], path: Path, title: str) -> Path:
    """Body-frame errors x_e, y_e, z_e, θ_e against time (Figs. 11, 16, 18)."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    names = (("x_e", "x_e [m]"), ("y_e", "y_e [m]"), ("z_e", "z_e [m]"), ("theta_e", "θ_e [rad]"))
    for ax, (col, ylabel) in zip(axes, names, strict=True):
        for label, s in runs.items():
            ax.plot(s["t_s"], s[col], lw=0.9, label=label)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def controls(s: Series, path: Path, title: str) -> Path:
    """Control inputs τu, τw, τr, command and saturated (Fig. 12)."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    names = (("u", "τu [N]"), ("w", "τw [N]"), ("r", "τr [N·m]"))
    for ax, (ch, ylabel) in zip(axes, names, strict=True):
        ax.plot(s["t_s"], s[f"tau_{ch}_cmd"], lw=0.6, alpha=0.6, label="command")
        ax.plot(s["t_s"], s[f"tau_{ch}"], lw=1.0, label="saturated")
        ax.plot(s["t_s"], s[f"tau_{ch}_act"], lw=0.8, ls=":", label="acting on plant")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def leso(s: Series, path: Path, title: str) -> Path:
    """LESO estimates against the plant's true velocities and lumped disturbances (Fig. 13)."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 7), sharex=True)
    rows = (
        ("z2u", "u", "u [m/s]", "z3u", "f_u", "f_u [m/s²]"),
        ("z2r", "r", "r [rad/s]", "z3r", "f_r", "f_r [rad/s²]"),
        ("z2w", "w", "w [m/s]", "z3w", "f_w", "f_w [m/s²]"),
    )
    for i, (est_v, true_v, lab_v, est_f, true_f, lab_f) in enumerate(rows):
        for j, (est, true, lab) in enumerate(((est_v, true_v, lab_v), (est_f, true_f, lab_f))):
            ax = axes[i][j]
            ax.plot(s["t_s"], s[true], "k", lw=1.2, label="plant truth")
            ax.plot(s["t_s"], s[est], lw=0.9, ls="--", label=f"LESO {est}")
            ax.set_ylabel(lab)
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=7)
    axes[0][0].set_title(f"{title}: velocities")
    axes[0][1].set_title("lumped disturbances")
    axes[-1][0].set_xlabel("t [s]")
    axes[-1][1].set_xlabel("t [s]")
    return _save(fig, path)


def demand_capacity(runs: Mapping[str, Series], path: Path, title: str) -> Path:
    """Demand against the actuator chain's capacity per axis, one column per run.

    Each run's series (:func:`hil_bridge.full_chain.demand_series`): ``t_s`` and, for c in
    u, w, r, ``tau_c`` (bounded command), ``tau_c_alloc`` (achieved), ``cap_c`` (capacity),
    ``dist_c`` (−f(v_ref)/b: the force tracking the reference takes against the lumped
    disturbance); magnitudes are drawn, as the capacity is one.
    """
    names = (("u", "|τu| [N]"), ("w", "|τw| [N]"), ("r", "|τr| [N·m]"))
    fig, axes = plt.subplots(3, len(runs), figsize=(6 * len(runs), 8), sharex=True, squeeze=False)
    for j, (label, s) in enumerate(runs.items()):
        for i, (c, ylabel) in enumerate(names):
            ax = axes[i][j]
            t = s["t_s"]
            ax.plot(t, np.abs(s[f"tau_{c}"]), lw=0.6, alpha=0.6, label="command (bounded)")
            ax.plot(t, np.abs(s[f"tau_{c}_alloc"]), lw=0.9, label="achieved")
            ax.plot(t, np.abs(s[f"dist_{c}"]), lw=0.9, ls=":", label="−f(v_ref)/b")
            ax.plot(t, s[f"cap_{c}"], "k--", lw=0.9, label="capacity")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
        axes[0][j].set_title(f"{title}: {label}")
        axes[-1][j].set_xlabel("t [s]")
    axes[0][0].legend(loc="upper right", fontsize=7)
    return _save(fig, path)


def td(s: Series, path: Path, title: str, dt_s: float) -> Path:
    """TD derivative estimates against the derivatives of u_d, r_d (Fig. 14)."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, (name, unit) in zip(axes, (("u_d", "m/s²"), ("r_d", "rad/s²")), strict=True):
        ax.plot(s["t_s"], np.gradient(s[name], dt_s), "k", lw=1.2, label=f"d{name}/dt")
        ax.plot(s["t_s"], s[f"{name}_dot"], lw=0.9, ls="--", label="estimate used")
        ax.set_ylabel(f"d{name}/dt [{unit}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right")
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def run_figures(s: Series, out_dir: Path, title: str, dt_s: float) -> list[Path]:
    """All figures of one run."""
    return [
        trajectory_3d({title: s}, out_dir / "fig_trajectory.png", title),
        errors({title: s}, out_dir / "fig_errors.png", title),
        controls(s, out_dir / "fig_controls.png", title),
        leso(s, out_dir / "fig_leso.png", title),
        td(s, out_dir / "fig_td.png", title, dt_s),
    ]
