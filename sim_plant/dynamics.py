"""TASR 3-DOF dynamics and its fixed-step RK4 integrator (SPEC §1, paper Eqs. 5-14, 41).

State (x, y, z, θ, u, r, w), world frame with z up (depth = -z), θ continuous (never
wrapped), body velocities u (surge), r (yaw rate), w (heave); sway, roll and pitch are
neglected (v = p = q = 0)::

    ẋ = u cos θ      ẏ = u sin θ      ż = w      θ̇ = r
    u̇ = a1 u_rel + a2 u_rel|u_rel| + a3 τu + Ωu
    ṙ = b1 r + b2 r|r| + b3 τr + Ωr
    ẇ = c1 w_rel + c2 w_rel|w_rel| + c3 τw + Ωw

with u_rel = u - (Vx cos θ + Vy sin θ) and w_rel = w - Vz the velocities relative to a
world-frame water current V (zero without a current, giving the paper's Eq. 41). The
model uses u|u| rather than the paper's u² (u² is anti-damping for u < 0).

Tuple orders, as in the paper's channels: τ = (τu, τw, τr) (the ``Wrench`` order of the
allocation), Ω = (Ωu, Ωr, Ωw) and accelerations (u̇, ṙ, ẇ) (the model's order).

Two integrators of the same classic RK4 (τ held over a substep, Ω and V given at the
substep's start, midpoint and end by a :class:`SubstepForcing`):

- :func:`integrate` / :func:`rk4_step`: plain Python floats, fully inlined, used by the
  plant (a few µs per substep);
- :func:`rk4_generic` / :func:`rk4_step_reference`: an obviously correct numpy version
  kept to cross-check the fast one.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from sim_plant.errors import PlantInputError
from sim_plant.params import PlantParams

FloatArray = npt.NDArray[np.float64]
Tau = tuple[float, float, float]  # (τu [N], τw [N], τr [N·m])
Omega = tuple[float, float, float]  # (Ωu [m/s²], Ωr [rad/s²], Ωw [m/s²])
Velocity3 = tuple[float, float, float]  # world-frame (Vx, Vy, Vz) [m/s]
Accel = tuple[float, float, float]  # (u̇ [m/s²], ṙ [rad/s²], ẇ [m/s²])

STATE_FIELDS = ("x", "y", "z", "theta", "u", "r", "w")


@dataclass(frozen=True, slots=True)
class PlantState:
    """True state of the robot."""

    x: float  # [m] world x
    y: float  # [m] world y
    z: float  # [m] world z, up (depth = -z)
    theta: float  # [rad] yaw θ, continuous
    u: float  # [m/s] surge velocity (body)
    r: float  # [rad/s] yaw rate
    w: float  # [m/s] heave velocity (up)

    @classmethod
    def at_rest(cls, x: float, y: float, z: float, theta: float) -> PlantState:
        """Pose (x, y, z, θ) with zero velocities."""
        return cls(float(x), float(y), float(z), float(theta), 0.0, 0.0, 0.0)

    def as_array(self) -> FloatArray:
        """The state as a float64 vector in the order x, y, z, θ, u, r, w."""
        return np.array(
            [self.x, self.y, self.z, self.theta, self.u, self.r, self.w], dtype=np.float64
        )

    @classmethod
    def from_array(cls, v: FloatArray) -> PlantState:
        """Inverse of :meth:`as_array`."""
        if v.shape != (7,):
            raise PlantInputError("state vector shape", v.shape, "(7,)")
        return cls(*(float(c) for c in v))


class SubstepForcing(NamedTuple):
    """Disturbance inputs of one RK4 substep [t0, t0 + h].

    Ω at the substep's start, midpoint and end (the end value is the left limit, so a
    disturbance held on a grid that the substep boundaries fall on switches between
    substeps, never inside one), and the world-frame water velocity held over the
    substep (its value at the midpoint).
    """

    omega_u0: float  # [m/s²] Ωu(t0)
    omega_r0: float  # [rad/s²] Ωr(t0)
    omega_w0: float  # [m/s²] Ωw(t0)
    omega_um: float  # [m/s²] Ωu(t0 + h/2)
    omega_rm: float  # [rad/s²] Ωr(t0 + h/2)
    omega_wm: float  # [m/s²] Ωw(t0 + h/2)
    omega_u1: float  # [m/s²] Ωu(t0 + h⁻)
    omega_r1: float  # [rad/s²] Ωr(t0 + h⁻)
    omega_w1: float  # [m/s²] Ωw(t0 + h⁻)
    current_x: float  # [m/s] Vx, world frame
    current_y: float  # [m/s] Vy, world frame
    current_z: float  # [m/s] Vz, world frame (up)


ZERO_FORCING = SubstepForcing(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def make_forcing(values: Iterable[float]) -> SubstepForcing:
    """A :class:`SubstepForcing` from its 12 values in field order (no per-field checks:
    the disturbance producers' fast path)."""
    f = tuple.__new__(SubstepForcing, values)
    if len(f) != len(SubstepForcing._fields):
        raise PlantInputError("forcing", f, f"{len(SubstepForcing._fields)} values")
    return f


def accelerations(
    params: PlantParams,
    state: PlantState,
    tau: Tau,
    omega: Omega,
    water: Velocity3 = (0.0, 0.0, 0.0),
) -> Accel:
    """True body accelerations (u̇, ṙ, ẇ) of Eq. 41 at ``state``.

    ``tau`` is (τu, τw, τr), ``omega`` (Ωu, Ωr, Ωw), ``water`` the world-frame current.
    """
    p = params
    tau_u, tau_w, tau_r = tau
    u_rel = state.u - (water[0] * math.cos(state.theta) + water[1] * math.sin(state.theta))
    w_rel = state.w - water[2]
    u_dot = p.a1 * u_rel + p.a2 * u_rel * abs(u_rel) + p.a3 * tau_u + omega[0]  # Eq. 41
    r_dot = p.b1 * state.r + p.b2 * state.r * abs(state.r) + p.b3 * tau_r + omega[1]
    w_dot = p.c1 * w_rel + p.c2 * w_rel * abs(w_rel) + p.c3 * tau_w + omega[2]
    return (u_dot, r_dot, w_dot)


def derivative(
    params: PlantParams,
    x: FloatArray,
    tau: Tau,
    omega: Omega,
    water: Velocity3 = (0.0, 0.0, 0.0),
) -> FloatArray:
    """Right-hand side of the model on a state vector (x, y, z, θ, u, r, w)."""
    th, u, r, w = x[3], x[4], x[5], x[6]
    acc = accelerations(params, PlantState.from_array(x), tau, omega, water)
    return np.array(
        [u * np.cos(th), u * np.sin(th), w, r, acc[0], acc[1], acc[2]], dtype=np.float64
    )


def rk4_generic(
    fun: Callable[[float, FloatArray], FloatArray], t: float, x: FloatArray, h: float
) -> FloatArray:
    """One classic RK4 step of ẋ = fun(t, x) from t to t + h (textbook form)."""
    k1 = fun(t, x)
    k2 = fun(t + h / 2, x + h / 2 * k1)
    k3 = fun(t + h / 2, x + h / 2 * k2)
    k4 = fun(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_step_reference(
    params: PlantParams, state: PlantState, tau: Tau, forcing: SubstepForcing, h_s: float
) -> PlantState:
    """One RK4 substep with :func:`rk4_generic` (numpy); slow, for cross-checking."""
    f = forcing
    water = (f.current_x, f.current_y, f.current_z)
    stages = {
        0.0: (f.omega_u0, f.omega_r0, f.omega_w0),
        h_s / 2: (f.omega_um, f.omega_rm, f.omega_wm),
        h_s: (f.omega_u1, f.omega_r1, f.omega_w1),
    }

    def fun(t: float, x: FloatArray) -> FloatArray:
        return derivative(params, x, tau, stages[t], water)

    return PlantState.from_array(rk4_generic(fun, 0.0, state.as_array(), h_s))


def integrate(
    params: PlantParams,
    state: PlantState,
    taus: Sequence[Tau],
    forcings: Sequence[SubstepForcing],
    h_s: float,
) -> PlantState:
    """Advance ``state`` by ``len(taus)`` RK4 substeps of ``h_s`` seconds.

    Substep i holds τ = ``taus[i]`` and uses ``forcings[i]``. Plain floats, inlined
    stages: this is the plant's inner loop. Equal to :func:`rk4_step_reference` to
    rounding: the same stages, with (ẋ, ẏ) as one complex u e^{iθ} and a current's
    projection Vx cos θ + Vy sin θ written |V| cos(θ - φ).
    """
    if len(taus) != len(forcings):
        raise PlantInputError("taus", f"{len(taus)} values", f"one per forcing ({len(forcings)})")
    a1, a2, a3 = params.a1, params.a2, params.a3
    b1, b2, b3 = params.b1, params.b2, params.b3
    c1, c2, c3 = params.c1, params.c2, params.c3
    x, y, z, th = state.x, state.y, state.z, state.theta
    u, r, w = state.u, state.r, state.w
    hh = 0.5 * h_s
    h6 = h_s / 6.0
    rect = cmath.rect  # u e^{iθ} = (u cos θ, u sin θ) in one call: ẋ + iẏ
    cos = math.cos
    vh = phi = 0.0
    for (tau_u, tau_w, tau_r), f in zip(taus, forcings, strict=True):
        ou0, or0, ow0, oum, orm, owm, ou1, or1, ow1, vx, vy, vz = f
        horizontal = vx != 0.0 or vy != 0.0  # still water: u_rel = u, no projection
        if horizontal:
            # Vx cos θ + Vy sin θ = |V| cos(θ - φ): one cosine a stage
            vh = math.hypot(vx, vy)
            phi = math.atan2(vy, vx)
        # k1 at (t0, X)
        k1p = rect(u, th)
        ur = u - vh * cos(th - phi) if horizontal else u
        wr = w - vz
        k1u = ur * (a1 + a2 * abs(ur)) + a3 * tau_u + ou0
        k1r = r * (b1 + b2 * abs(r)) + b3 * tau_r + or0
        k1w = wr * (c1 + c2 * abs(wr)) + c3 * tau_w + ow0
        # k2 at (t0 + h/2, X + h/2 k1)
        gu = a3 * tau_u + oum
        gr = b3 * tau_r + orm
        gw = c3 * tau_w + owm
        th2 = th + hh * r
        u2 = u + hh * k1u
        r2 = r + hh * k1r
        w2 = w + hh * k1w
        k2p = rect(u2, th2)
        ur = u2 - vh * cos(th2 - phi) if horizontal else u2
        wr = w2 - vz
        k2u = ur * (a1 + a2 * abs(ur)) + gu
        k2r = r2 * (b1 + b2 * abs(r2)) + gr
        k2w = wr * (c1 + c2 * abs(wr)) + gw
        # k3 at (t0 + h/2, X + h/2 k2)
        th3 = th + hh * r2
        u3 = u + hh * k2u
        r3 = r + hh * k2r
        w3 = w + hh * k2w
        k3p = rect(u3, th3)
        ur = u3 - vh * cos(th3 - phi) if horizontal else u3
        wr = w3 - vz
        k3u = ur * (a1 + a2 * abs(ur)) + gu
        k3r = r3 * (b1 + b2 * abs(r3)) + gr
        k3w = wr * (c1 + c2 * abs(wr)) + gw
        # k4 at (t0 + h, X + h k3)
        th4 = th + h_s * r3
        u4 = u + h_s * k3u
        r4 = r + h_s * k3r
        w4 = w + h_s * k3w
        k4p = rect(u4, th4)
        ur = u4 - vh * cos(th4 - phi) if horizontal else u4
        wr = w4 - vz
        k4u = ur * (a1 + a2 * abs(ur)) + a3 * tau_u + ou1
        k4r = r4 * (b1 + b2 * abs(r4)) + b3 * tau_r + or1
        k4w = wr * (c1 + c2 * abs(wr)) + c3 * tau_w + ow1
        # X + h/6 (k1 + 2 k2 + 2 k3 + k4); ż = w and θ̇ = r, so those k's are w_i and r_i
        dp = h6 * (k1p + 2.0 * (k2p + k3p) + k4p)
        x += dp.real
        y += dp.imag
        z += h6 * (w + 2.0 * (w2 + w3) + w4)
        th += h6 * (r + 2.0 * (r2 + r3) + r4)
        u += h6 * (k1u + 2.0 * (k2u + k3u) + k4u)
        r += h6 * (k1r + 2.0 * (k2r + k3r) + k4r)
        w += h6 * (k1w + 2.0 * (k2w + k3w) + k4w)
    return PlantState(x, y, z, th, u, r, w)


def rk4_step(
    params: PlantParams, state: PlantState, tau: Tau, forcing: SubstepForcing, h_s: float
) -> PlantState:
    """One fast RK4 substep of ``h_s`` seconds with τ held (see :func:`integrate`)."""
    return integrate(params, state, (tau,), (forcing,), h_s)
