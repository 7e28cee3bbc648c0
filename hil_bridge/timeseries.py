"""Per-tick time series of a closed-loop run, preallocated (never grown per step).

Columns (one row per 20 ms control tick, SI units, world frame z up):

==================  =====================================================================
column              meaning
==================  =====================================================================
t_s                 tick time [s]
x y z theta         plant truth pose [m, m, m, rad] (theta continuous)
u r w               plant truth body velocities [m/s, rad/s, m/s]
x_r y_r z_r         reference position [m]
theta_ref           reference heading [rad]
u_ref r_ref w_ref   reference velocities [m/s, rad/s, m/s]
x_e y_e z_e         body-frame errors of SPEC §3 [m] (Eq. 15), plant truth vs reference
theta_e             heading error wrapped to (−π, π] [rad]
u_d r_d w_d         outer-loop outputs, Eq. 24 [m/s, rad/s, m/s]
u_d_dot r_d_dot     derivative estimates the inner loop used (TD v2 or difference)
w_d_dot             ẇ_d [m/s²]
td_u_v1 td_r_v1     TD tracking signals of u_d, r_d
z1u z2u z3u         surge LESO: arc length [m], u [m/s], lumped disturbance [m/s²]
z1r z2r z3r         yaw LESO: θ [rad], r [rad/s], lumped disturbance [rad/s²]
z1w z2w z3w         heave LESO: z [m], w [m/s], lumped disturbance [m/s²]
f_u f_r f_w         TRUE lumped disturbance of each channel: true acceleration − b_nom·τ
tau_u tau_w tau_r   saturated command [N, N, N·m]
tau_u_cmd ...       command before saturation
tau_u_act ...       τ acting on the plant (= command for ideal actuators; B(γ)F otherwise)
==================  =====================================================================
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

COLUMNS: tuple[str, ...] = (
    "t_s",
    "x", "y", "z", "theta", "u", "r", "w",
    "x_r", "y_r", "z_r", "theta_ref", "u_ref", "r_ref", "w_ref",
    "x_e", "y_e", "z_e", "theta_e",
    "u_d", "r_d", "w_d", "u_d_dot", "r_d_dot", "w_d_dot", "td_u_v1", "td_r_v1",
    "z1u", "z2u", "z3u", "z1r", "z2r", "z3r", "z1w", "z2w", "z3w",
    "f_u", "f_r", "f_w",
    "tau_u", "tau_w", "tau_r",
    "tau_u_cmd", "tau_w_cmd", "tau_r_cmd",
    "tau_u_act", "tau_w_act", "tau_r_act",
)  # fmt: skip

FloatArray = npt.NDArray[np.float64]


class TimeSeries:
    """A fixed-size table: ``n_ticks`` rows × :data:`COLUMNS`."""

    def __init__(self, n_ticks: int) -> None:
        self.n = n_ticks
        self.data: FloatArray = np.full((n_ticks, len(COLUMNS)), np.nan)
        self.index = {name: i for i, name in enumerate(COLUMNS)}
        self.rows = 0

    def col(self, name: str) -> FloatArray:
        """One column over the rows written so far (a view)."""
        return self.data[: self.rows, self.index[name]]

    def save(self, path: Path, fmt: str = "npz") -> Path:
        """Write as ``timeseries.npz`` (one array per column) or ``timeseries.csv``."""
        if fmt == "csv":
            out = path.with_suffix(".csv")
            np.savetxt(
                out,
                self.data[: self.rows],
                delimiter=",",
                header=",".join(COLUMNS),
                comments="",
                fmt="%.17g",
            )
            return out
        out = path.with_suffix(".npz")
        arrays: dict[str, Any] = {name: self.col(name) for name in COLUMNS}
        np.savez_compressed(out, **arrays)
        return out


def load(path: Path) -> dict[str, FloatArray]:
    """Read a time-series file written by :meth:`TimeSeries.save`."""
    if path.suffix == ".csv":
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        header = path.read_text(encoding="utf-8").split("\n", 1)[0].split(",")
        return {name: table[:, i] for i, name in enumerate(header)}
    with np.load(path) as npz:
        return {name: npz[name] for name in npz.files}
