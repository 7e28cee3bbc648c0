"""What the control law's observer predicts for the next samples (the innovation gate's ŷ).

After tick k the LESO holds z1(k+1) = z1 + T (z2 − β1 e) of each channel (Eq. 44): the
yaw channel's z1 is the heading θ̂, the heave channel's the depth ẑ, the surge channel's
the arc length ŝ (Eq. 45). The fix is predicted as the last position the law used,
advanced by ŝ − s along the heading midway between the last θ and θ̂ (the law's Eq. 45
in reverse). :func:`predict` only reads the law's state, so the control path stays bit for
bit what it was; it converts to SI units at the edge, as the binding does.

:func:`rest_channels` is the one write, and only for a lost input (DEGRADED): the observer
channels that input drives are set at rest with no disturbance (z2 = z3 = 0) and, fed their
own prediction, stay there, so the law asks no thrust or moment of them — the estimate of
the disturbance it had when the input failed (learnt from the faulty samples) is not acted
on blind.

None when there is no prediction: the law has not started, or it has no observer (the
BSC baseline); the app then judges samples on plausibility alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from firmware_py.reference.controller import ControllerState
from firmware_py.reference.leso import LesoState
from firmware_py.reference.params import ControllerKind
from firmware_py.stm32.binding import FixedControlLaw
from firmware_py.stm32.control_q import ControlStateQ
from firmware_py.stm32.leso_q import LesoStateQ
from firmware_py.stm32.qformats import ANGLE_FRAC, POS_FRAC
from firmware_py.stm32.qmath import wrap32
from firmware_py.tick import FloatFirmware, TickFirmware


@dataclass(frozen=True, slots=True)
class Prediction:
    """The observer's prediction of tick k+1's measurements (SI units, world frame)."""

    theta: float  # [rad] θ̂, continuous (the yaw LESO's z1)
    z: float  # [m] ẑ, z up (the heave LESO's z1)
    x: float  # [m] x̂ of the fix
    y: float  # [m] ŷ of the fix


def _advance(x: float, y: float, ds: float, theta0: float, theta1: float) -> tuple[float, float]:
    mid = 0.5 * (theta0 + theta1)
    return x + ds * math.cos(mid), y + ds * math.sin(mid)


def _from_q(s: ControlStateQ) -> Prediction:
    a, p = 1 << ANGLE_FRAC, 1 << POS_FRAC
    theta = s.leso_r.z1 / a
    ds = wrap32(s.leso_u.z1 - s.s) / p  # the arc length is modular (512 m)
    x, y = _advance(s.x_prev / p, s.y_prev / p, ds, s.theta / a, theta)
    return Prediction(theta, s.leso_w.z1 / p, x, y)


def _from_float(s: ControllerState) -> Prediction:
    x, y = _advance(s.x_prev, s.y_prev, s.leso_u.z1 - s.s, s.theta, s.leso_r.z1)
    return Prediction(s.leso_r.z1, s.leso_w.z1, x, y)


def predict(control: TickFirmware | None) -> Prediction | None:
    """The observer's prediction of the next samples, or None (no law, not started, BSC)."""
    if isinstance(control, FixedControlLaw):
        sq = control.state
        if not sq.started or control.params.kind is ControllerKind.BSC:
            return None
        return _from_q(sq)
    if isinstance(control, FloatFirmware):
        sf = control.state
        if not sf.started or control.params.kind is ControllerKind.BSC:
            return None
        return _from_float(sf)
    return None


def rest_channels(control: TickFirmware | None, *, surge: bool, yaw: bool) -> None:
    """Set the surge and/or yaw observer channels of ``control`` at rest (z2 = z3 = 0)."""
    if isinstance(control, FixedControlLaw):
        sq = control.state
        lu, lr = sq.leso_u, sq.leso_r
        control.state = replace(
            sq,
            leso_u=LesoStateQ(lu.z1, 0, 0) if surge else lu,
            leso_r=LesoStateQ(lr.z1, 0, 0) if yaw else lr,
        )
        core = getattr(control, "core", None)  # the C build: its state is the C struct
        if core is not None:
            for channel, rest in (("leso_u", surge), ("leso_r", yaw)):
                if rest:
                    c_state = getattr(core.state, channel)
                    c_state.z2, c_state.z3 = 0, 0
    elif isinstance(control, FloatFirmware):
        sf = control.state
        fu, fr = sf.leso_u, sf.leso_r
        control.state = replace(
            sf,
            leso_u=LesoState(fu.z1, 0.0, 0.0) if surge else fu,
            leso_r=LesoState(fr.z1, 0.0, 0.0) if yaw else fr,
        )


__all__ = ["Prediction", "predict", "rest_channels"]
