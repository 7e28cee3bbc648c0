"""The float64 golden model of the STM32 control tick (SPEC §3-7).

One tick, in the order the fixed-point firmware follows:

1. ``control_step``: unwrap the IMU yaw, accumulate the surge arc length (Eq. 45),
   body-frame errors (Eq. 15), outer loop r_d → TD_r → u_d → TD_u, w_d (Eq. 24),
   inner loop (Eq. 46, or Eq. 34 for BSC) with the LESO estimates z(k), saturation.
2. ``observer_step``: the LESO update z(k+1) from y(k) and the τ actually applied in
   tick k (the saturated command, or the achieved τ after thrust allocation).

The estimates used at tick k were therefore predicted from data up to k−1 and the τ of
k−1: the discrete LESO of Eq. 44 is causal without an extra delay.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

from firmware_py.reference.backstepping import (
    BodyErrors,
    Desired,
    Pose,
    Velocities,
    body_errors,
    bsc_inner_loop,
    desired_heave,
    desired_surge,
    desired_yaw_rate,
    desired_yaw_rate_dot,
    leso_inner_loop,
    saturate,
    x_bar,
)
from firmware_py.reference.leso import (
    LesoState,
    gap_gain_table,
    leso_init,
    leso_step,
    wrap_pi,
)
from firmware_py.reference.params import ControllerKind, ControllerParams, LesoChannel
from firmware_py.reference.td import TdState, td_init, td_step
from firmware_py.signals import Measurement, Reference, Wrench


@dataclass(frozen=True, slots=True)
class ControllerState:
    """Everything the controller remembers between ticks (static state in the C firmware)."""

    started: bool = False
    yaw_raw_prev: float = 0.0  # [rad] last IMU reading, (−π, π]
    theta: float = 0.0  # [rad] continuous (unwrapped) yaw
    s: float = 0.0  # [m] surge arc length along the heading (Eq. 45)
    x_prev: float = 0.0  # [m] last position fix
    y_prev: float = 0.0  # [m]
    z: float = 0.0  # [m] last depth-sensor z
    leso_u: LesoState = field(default_factory=LesoState)
    leso_r: LesoState = field(default_factory=LesoState)
    leso_w: LesoState = field(default_factory=LesoState)
    td_u: TdState = field(default_factory=TdState)
    td_r: TdState = field(default_factory=TdState)
    u_d_prev: float = 0.0  # [m/s] for backward differences
    r_d_prev: float = 0.0  # [rad/s]


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One tick's command and the internals telemetry and recording report."""

    t_us: int
    tau_u: float  # [N] saturated command
    tau_w: float  # [N]
    tau_r: float  # [N·m]
    tau_u_cmd: float  # [N] before saturation
    tau_w_cmd: float  # [N]
    tau_r_cmd: float  # [N·m]
    x_e: float  # [m]
    y_e: float  # [m]
    z_e: float  # [m]
    theta_e: float  # [rad]
    x_bar: float  # [m]
    u_d: float  # [m/s]
    r_d: float  # [rad/s]
    w_d: float  # [m/s]
    u_d_dot: float  # [m/s²] derivative estimate used (TD v2, or difference)
    r_d_dot: float  # [rad/s²]
    w_d_dot: float  # [m/s²]
    td_u_v1: float  # [m/s] TD tracking of u_d
    td_r_v1: float  # [rad/s] TD tracking of r_d
    z1u: float  # [m] LESO estimates used this tick
    z2u: float  # [m/s]
    z3u: float  # [m/s²]
    z1r: float  # [rad]
    z2r: float  # [rad/s]
    z3r: float  # [rad/s²]
    z1w: float  # [m]
    z2w: float  # [m/s]
    z3w: float  # [m/s²]
    theta: float  # [rad] continuous yaw
    s: float  # [m] arc length

    @property
    def tau(self) -> Wrench:
        """The saturated command as a wrench."""
        return Wrench(self.tau_u, self.tau_w, self.tau_r)


def _measure(s: ControllerState, m: Measurement) -> tuple[float, float]:
    """Continuous yaw and arc length after this tick's measurement (SPEC §7)."""
    if not s.started:
        return m.yaw, 0.0
    theta = s.theta + wrap_pi(m.yaw - s.yaw_raw_prev)
    mid = 0.5 * (theta + s.theta)  # θ̄: mid-step yaw, so that ṡ = u
    arc = s.s + math.cos(mid) * (m.x - s.x_prev) + math.sin(mid) * (m.y - s.y_prev)
    return theta, arc


def control_step(
    p: ControllerParams, s: ControllerState, m: Measurement, ref: Reference
) -> tuple[ControllerState, ControlOutput]:
    """Compute tick k's command from the measurement and reference (the LESO is not updated)."""
    g = p.gains
    theta, arc = _measure(s, m)
    if s.started:
        lu, lr, lw = s.leso_u, s.leso_r, s.leso_w
    else:
        lu, lr, lw = leso_init(arc), leso_init(theta), leso_init(m.z)

    e: BodyErrors = body_errors(Pose(ref.x, ref.y, ref.z, ref.theta), Pose(m.x, m.y, m.z, theta))
    r_d = desired_yaw_rate(g, e, ref.u, ref.r)  # Eq. 24b

    kind = p.kind
    if kind is ControllerKind.TDS_LESO_BSC:
        td_r = td_step(p.td_r, s.td_r if s.started else td_init(r_d), r_d)
        r_d_dot = td_r.v2  # ṙ_d estimated by the TD (Eq. 37)
    elif kind is ControllerKind.LESO_BSC:
        td_r = s.td_r
        r_d_dot = desired_yaw_rate_dot(
            g, e, u_ref=ref.u, u_ref_dot=ref.u_dot, r_ref=ref.r, r_ref_dot=ref.r_dot
        )  # Eq. 26
    else:  # BSC: backward difference over one control period
        td_r = s.td_r
        r_d_dot = (r_d - s.r_d_prev) / p.T if s.started else 0.0

    u_d = desired_surge(g, e, ref.u, r_d, r_d_dot)  # Eq. 24a
    if kind is ControllerKind.TDS_LESO_BSC:
        td_u = td_step(p.td_u, s.td_u if s.started else td_init(u_d), u_d)
        u_d_dot = td_u.v2
    else:
        td_u = s.td_u
        u_d_dot = (u_d - s.u_d_prev) / p.T if s.started else 0.0
    w_d = desired_heave(g, e, ref.w)  # Eq. 24c
    xbar = x_bar(g, e, r_d)

    if kind is ControllerKind.BSC:
        w_d_dot = ref.w_dot + g.k5 * (ref.w - m.w)  # ż_e = w_ref − w
        d = Desired(xbar, u_d, u_d_dot, r_d, r_d_dot, w_d, w_d_dot)
        tu, tw, tr = bsc_inner_loop(g, p.model, e, d, Velocities(m.u, m.r, m.w))
    else:
        w_d_dot = ref.w_dot + g.k5 * (ref.w - lw.z2)  # SPEC §5: ẇ_d with the LESO's w
        d = Desired(xbar, u_d, u_d_dot, r_d, r_d_dot, w_d, w_d_dot)
        v = Velocities(lu.z2, lr.z2, lw.z2, lu.z3, lr.z3, lw.z3)
        tu, tw, tr = leso_inner_loop(g, p.model, e, d, v)

    b = p.bounds
    out = ControlOutput(
        t_us=m.t_us,
        tau_u=saturate(tu, b.tau_u_max),
        tau_w=saturate(tw, b.tau_w_max),
        tau_r=saturate(tr, b.tau_r_max),
        tau_u_cmd=tu,
        tau_w_cmd=tw,
        tau_r_cmd=tr,
        x_e=e.x_e,
        y_e=e.y_e,
        z_e=e.z_e,
        theta_e=e.theta_e,
        x_bar=xbar,
        u_d=u_d,
        r_d=r_d,
        w_d=w_d,
        u_d_dot=u_d_dot,
        r_d_dot=r_d_dot,
        w_d_dot=w_d_dot,
        td_u_v1=td_u.v1,
        td_r_v1=td_r.v1,
        z1u=lu.z1,
        z2u=lu.z2,
        z3u=lu.z3,
        z1r=lr.z1,
        z2r=lr.z2,
        z3r=lr.z3,
        z1w=lw.z1,
        z2w=lw.z2,
        z3w=lw.z3,
        theta=theta,
        s=arc,
    )
    state = ControllerState(
        started=True,
        yaw_raw_prev=m.yaw,
        theta=theta,
        s=arc,
        x_prev=m.x,
        y_prev=m.y,
        z=m.z,
        leso_u=lu,
        leso_r=lr,
        leso_w=lw,
        td_u=td_u,
        td_r=td_r,
        u_d_prev=u_d,
        r_d_prev=r_d,
    )
    return state, out


@functools.cache
def _gap_gains(ch: LesoChannel) -> tuple[tuple[float, float, float], ...]:
    return gap_gain_table(ch)


def _leso(
    ch: LesoChannel, s: LesoState, y: float, tau: float, *, gap: int, wrap: bool = False
) -> LesoState:
    gains = _gap_gains(ch) if gap > 0 else ()
    return leso_step(ch, s, y, tau, wrap=wrap, gap=gap, gains=gains)


def observer_step(
    p: ControllerParams,
    s: ControllerState,
    applied: Wrench,
    gaps: tuple[int, int, int] = (0, 0, 0),
) -> ControllerState:
    """Eq. 44 for the three channels with this tick's measurements and the applied τ.

    ``gaps``: the ticks each channel (surge, yaw, heave) missed before this sample
    (:attr:`Measurement.gaps`).
    """
    if p.kind is ControllerKind.BSC:
        return s  # the baseline has no observer
    gap_u, gap_r, gap_w = gaps
    return ControllerState(
        started=s.started,
        yaw_raw_prev=s.yaw_raw_prev,
        theta=s.theta,
        s=s.s,
        x_prev=s.x_prev,
        y_prev=s.y_prev,
        z=s.z,
        leso_u=_leso(p.leso_u, s.leso_u, s.s, applied.tau_u, gap=gap_u),
        leso_r=_leso(p.leso_r, s.leso_r, s.theta, applied.tau_r, gap=gap_r, wrap=True),
        leso_w=_leso(p.leso_w, s.leso_w, s.z, applied.tau_w, gap=gap_w),
        td_u=s.td_u,
        td_r=s.td_r,
        u_d_prev=s.u_d_prev,
        r_d_prev=s.r_d_prev,
    )
