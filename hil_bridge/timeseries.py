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
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from sim_plant.dynamics import accelerations

if TYPE_CHECKING:
    from firmware_py.reference.backstepping import BodyErrors
    from firmware_py.reference.controller import ControlOutput
    from firmware_py.reference.params import NominalModel
    from firmware_py.signals import Reference
    from sim_plant.dynamics import PlantState
    from sim_plant.plant import Plant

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


def write_world_row(
    ts: TimeSeries,
    k: int,
    *,
    t_us: int,
    s: PlantState,
    ref: Reference,
    errors: BodyErrors,
    tau_act: tuple[float, float, float],
    plant: Plant,
    nominal: NominalModel,
) -> None:
    """Row ``k``: truth, reference, Eq. 15 errors, τ acting and the true lumped disturbance.

    The true lumped disturbance of each LESO channel is the plant's true acceleration minus
    the nominal input gain times the acting τ (Eq. 12's f). Every mode fills its rows here.
    """
    row = ts.data[k]
    c = ts.index
    row[c["t_s"]] = t_us * 1e-6
    row[c["x"] : c["x"] + 7] = (s.x, s.y, s.z, s.theta, s.u, s.r, s.w)
    row[c["x_r"] : c["x_r"] + 7] = (ref.x, ref.y, ref.z, ref.theta, ref.u, ref.r, ref.w)
    row[c["x_e"] : c["x_e"] + 4] = (errors.x_e, errors.y_e, errors.z_e, errors.theta_e)
    row[c["tau_u_act"] : c["tau_u_act"] + 3] = tau_act
    omega = plant.disturbance.omega(t_us)
    water = plant.disturbance.water_velocity(t_us)
    du, dr, dw = accelerations(plant.params, s, tau_act, omega, water)
    row[c["f_u"] : c["f_u"] + 3] = (
        du - nominal.a3 * tau_act[0],
        dr - nominal.b3 * tau_act[2],
        dw - nominal.c3 * tau_act[1],
    )
    ts.rows = k + 1


def write_control_row(ts: TimeSeries, k: int, o: ControlOutput | None) -> None:
    """Row ``k``'s firmware internals: outer loop, TDs, LESOs and τ (zero τ without a law)."""
    row = ts.data[k]
    c = ts.index
    if o is None:  # a tick without a control result applied zero τ
        row[c["tau_u"] : c["tau_u"] + 6] = 0.0
        return
    row[c["u_d"] : c["u_d"] + 17] = (
        o.u_d, o.r_d, o.w_d, o.u_d_dot, o.r_d_dot, o.w_d_dot, o.td_u_v1, o.td_r_v1,
        o.z1u, o.z2u, o.z3u, o.z1r, o.z2r, o.z3r, o.z1w, o.z2w, o.z3w,
    )  # fmt: skip
    row[c["tau_u"] : c["tau_u"] + 6] = (
        o.tau_u, o.tau_w, o.tau_r, o.tau_u_cmd, o.tau_w_cmd, o.tau_r_cmd,
    )  # fmt: skip
