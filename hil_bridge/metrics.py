"""Run metrics: RMS of the body-frame errors, saturation, TD derivative tracking."""

from __future__ import annotations

from typing import Any

import numpy as np

from hil_bridge.timeseries import FloatArray

ERROR_AXES = {"x": "x_e", "y": "y_e", "z": "z_e", "theta": "theta_e"}


def rms(values: FloatArray) -> float:
    """Root mean square (NaN for an empty window)."""
    if values.size == 0:
        return float("nan")
    return float(np.sqrt(np.mean(values * values)))


def error_rms(series: dict[str, FloatArray], t_from_s: float = 0.0) -> dict[str, float]:
    """RMS of x_e, y_e, z_e, θ_e over t ≥ ``t_from_s`` (SPEC §8: whole run and settled)."""
    mask = series["t_s"] >= t_from_s - 1e-9
    return {axis: rms(series[col][mask]) for axis, col in ERROR_AXES.items()}


def saturation(series: dict[str, FloatArray], bounds: dict[str, float]) -> dict[str, Any]:
    """Per channel: peak |τ| of the command and fraction of ticks saturated."""
    out: dict[str, Any] = {}
    for ch, limit in bounds.items():
        cmd = series[f"tau_{ch}_cmd"]
        out[ch] = {
            "peak_abs": float(np.max(np.abs(series[f"tau_{ch}"]))) if cmd.size else 0.0,
            "peak_abs_cmd": float(np.max(np.abs(cmd))) if cmd.size else 0.0,
            "limit": limit,
            "saturated_fraction": float(np.mean(np.abs(cmd) > limit)) if cmd.size else 0.0,
        }
    return out


def central_difference(values: FloatArray, dt_s: float) -> FloatArray:
    """``numpy.gradient`` of samples ``dt_s`` apart; NaN for a one-tick run (no derivative)."""
    if values.size < 2:
        return np.full(values.shape, np.nan)
    return np.gradient(values, dt_s)


def td_tracking_rms(
    series: dict[str, FloatArray], t_from_s: float, dt_s: float
) -> dict[str, float]:
    """RMS of TD derivative estimates against the derivative of u_d, r_d (central difference).

    The "true" derivative of the sampled u_d(t_k) is taken by ``numpy.gradient`` (second-order
    central differences); the TD's v2 estimates the same quantity (paper Sec. 4.1).
    """
    mask = series["t_s"] >= t_from_s - 1e-9
    out = {}
    for name in ("u_d", "r_d"):
        true_dot = central_difference(series[name], dt_s)
        out[name] = rms((series[f"{name}_dot"] - true_dot)[mask])
    return out


def leso_tracking(series: dict[str, FloatArray], t_from_s: float) -> dict[str, dict[str, float]]:
    """Max and RMS of LESO estimate errors after ``t_from_s``: z2 vs truth, z3 vs true f."""
    mask = series["t_s"] >= t_from_s - 1e-9
    pairs = {
        "u": ("z2u", "u"), "r": ("z2r", "r"), "w": ("z2w", "w"),
        "f_u": ("z3u", "f_u"), "f_r": ("z3r", "f_r"), "f_w": ("z3w", "f_w"),
    }  # fmt: skip
    out: dict[str, dict[str, float]] = {}
    for key, (est, true) in pairs.items():
        err = (series[est] - series[true])[mask]
        out[key] = {
            "max_abs_error": float(np.max(np.abs(err))) if err.size else float("nan"),
            "rms_error": rms(err),
            "rms_truth": rms(series[true][mask]),
        }
    return out
