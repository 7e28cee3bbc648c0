"""Plant parameters of the TASR 3-DOF model (SPEC §1, paper Eqs. 5-14, 41).

    u̇ = a1 u + a2 u|u| + a3 τu + Ωu
    ṙ = b1 r + b2 r|r| + b3 τr + Ωr
    ẇ = c1 w + c2 w|w| + c3 τw + Ωw

The input gains a3, b3, c3 are the paper's identified values (Sec. 4). The paper does not
give the damping coefficients a1, a2, b1, b2, c1, c2 (they come from its ref. [22]); the
nominal values here are this project's choice, consistent with the gains, speeds below
0.5 m/s and the actuator bounds (linear time constants of about 0.5 s).

Model uncertainty for robustness runs: the plant uses :meth:`PlantParams.scaled` or
:meth:`PlantParams.perturbed` copies while the controller keeps the nominal values.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sim_plant._validate import non_negative, non_positive, positive
from sim_plant.errors import PlantParameterError

DAMPING_FIELDS = ("a1", "a2", "b1", "b2", "c1", "c2")
GAIN_FIELDS = ("a3", "b3", "c3")
# Order of the coefficients, also the order of the random draws of ``perturbed``.
COEFFICIENT_FIELDS = ("a1", "a2", "a3", "b1", "b2", "b3", "c1", "c2", "c3")
BOUND_FIELDS = ("tau_u_max", "tau_w_max", "tau_r_max")


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Coefficients of the 3-DOF model and the controller's output bounds.

    Damping coefficients must be ≤ 0, input gains and bounds > 0, all finite; a bad value
    raises :class:`~sim_plant.errors.PlantParameterError` naming the field.
    """

    a1: float = -1.92  # [1/s] surge linear damping (d11 = 0.8 in force units)
    a2: float = -7.68  # [1/m] surge quadratic damping, on u|u| (X_u = 3.2)
    a3: float = 2.4  # [1/kg] = (m/s²)/N surge input gain (paper Sec. 4)
    b1: float = -2.4  # [1/s] yaw linear damping (d33 = 0.005)
    b2: float = -11.6  # [1/rad] yaw quadratic damping, on r|r| (N_r = 0.0244)
    b3: float = 476.2  # [(rad/s²)/(N·m)] yaw input gain (paper Sec. 4)
    c1: float = -2.24  # [1/s] heave linear damping (d22 = 0.8)
    c2: float = -8.96  # [1/m] heave quadratic damping, on w|w| (Z_w = 3.2)
    c3: float = 2.8  # [1/kg] = (m/s²)/N heave input gain (paper Sec. 4)
    tau_u_max: float = 4.0  # [N] controller surge bound, τu ∈ [-4, 4]
    tau_w_max: float = 4.0  # [N] controller heave bound, τw ∈ [-4, 4]
    tau_r_max: float = 0.5  # [N·m] controller yaw bound, τr ∈ [-0.5, 0.5]

    def __post_init__(self) -> None:
        for name in DAMPING_FIELDS:
            object.__setattr__(self, name, non_positive(name, getattr(self, name)))
        for name in (*GAIN_FIELDS, *BOUND_FIELDS):
            object.__setattr__(self, name, positive(name, getattr(self, name)))

    def scaled(self, damping: float = 1.0, gain: float = 1.0) -> PlantParams:
        """Copy with a1, a2, b1, b2, c1, c2 multiplied by ``damping`` (≥ 0) and a3, b3, c3
        by ``gain`` (> 0); the output bounds are unchanged."""
        d = non_negative("damping", damping)
        g = positive("gain", gain)
        changes = {name: getattr(self, name) * d for name in DAMPING_FIELDS}
        changes.update({name: getattr(self, name) * g for name in GAIN_FIELDS})
        return dataclasses.replace(self, **changes)

    def perturbed(self, rng: np.random.Generator, rel: float) -> PlantParams:
        """Copy with each of the nine coefficients multiplied by an independent 1 + U(-rel, rel).

        ``rel`` must be in [0, 1) so that no coefficient changes sign. The nine factors are
        drawn in one call, in the order a1, a2, a3, b1, b2, b3, c1, c2, c3.
        """
        if not isinstance(rng, np.random.Generator):
            raise PlantParameterError("rng", rng, "a numpy.random.Generator")
        r = non_negative("rel", rel)
        if r >= 1.0:
            raise PlantParameterError("rel", rel, "a relative spread in [0, 1)")
        factors = 1.0 + rng.uniform(-r, r, size=len(COEFFICIENT_FIELDS))
        changes = {
            name: getattr(self, name) * float(f)
            for name, f in zip(COEFFICIENT_FIELDS, factors, strict=True)
        }
        return dataclasses.replace(self, **changes)
