"""Signals crossing the firmware boundary, one record per control tick.

World frame: x, y horizontal, z up (depth is -z), yaw θ about z, counter-clockwise
positive; body velocities u (surge), r (yaw rate), w (heave). SPEC §1-2.
Timestamps first, integer microseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

CONTROL_PERIOD_US = 20_000  # [µs] one control tick (50 Hz)
CONTROL_PERIOD_S = CONTROL_PERIOD_US * 1e-6  # [s]


@dataclass(frozen=True, slots=True)
class Reference:
    """One sample of the planner's reference (SPEC §2, Eqs. 47, 49)."""

    t_us: int  # [µs] time the sample is valid for
    x: float  # [m] x_r
    y: float  # [m] y_r
    z: float  # [m] z_r (z up)
    vx: float  # [m/s] ẋ_r
    vy: float  # [m/s] ẏ_r
    vz: float  # [m/s] ż_r
    ax: float  # [m/s²] ẍ_r
    ay: float  # [m/s²] ÿ_r
    az: float  # [m/s²] z̈_r
    theta: float  # [rad] θ_ref, continuous (unwrapped)
    u: float  # [m/s] u_ref = sqrt(ẋ_r² + ẏ_r²)
    r: float  # [rad/s] r_ref
    w: float  # [m/s] w_ref = ż_r
    u_dot: float  # [m/s²] u̇_ref
    r_dot: float  # [rad/s²] ṙ_ref
    w_dot: float  # [m/s²] ẇ_ref


@dataclass(frozen=True, slots=True)
class Measurement:
    """What the firmware measures in one tick: position fix, depth, IMU yaw, and the
    measured body velocities.

    ``u``, ``w`` come from the DVL (surge and heave over ground), ``r`` is the IMU's yaw
    rate. Only the BSC baseline reads them (SPEC §5: it has no observer, so it feeds the
    measured velocities back where the paper feeds the true ones); the LESO laws never do.
    """

    t_us: int  # [µs] time of the newest sample
    x: float  # [m] global position fix
    y: float  # [m] global position fix
    z: float  # [m] from the pressure sensor (z up; depth = -z)
    yaw: float  # [rad] IMU yaw in (-π, π]
    u: float = 0.0  # [m/s] DVL surge velocity (BSC baseline only)
    r: float = 0.0  # [rad/s] IMU yaw rate (BSC baseline only)
    w: float = 0.0  # [m/s] DVL heave velocity, z up (BSC baseline only)
    # [ticks] per observer channel (surge, yaw, heave): the ticks missed before this
    # sample, whose value the firmware replaced by the observer's prediction (0: the last
    # tick's sample was measured too, or this one is itself a prediction)
    gaps: tuple[int, int, int] = (0, 0, 0)


@dataclass(frozen=True, slots=True)
class Wrench:
    """Generalized force τ = [τu, τw, τr] (SPEC §1)."""

    tau_u: float  # [N] surge force
    tau_w: float  # [N] heave force
    tau_r: float  # [N·m] yaw moment
