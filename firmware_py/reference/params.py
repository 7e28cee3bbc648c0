"""Parameters of the TDs-LESO-BSC control law (paper Sec. 4; SPEC §4-7).

All gains are the paper's; the nominal model (a1..c3) is the controller's own copy of the
plant model it was designed for (the firmware never sees the simulated plant).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from firmware_py.errors import ParameterError
from firmware_py.signals import CONTROL_PERIOD_S


class ControllerKind(enum.Enum):
    """Which control law runs (SPEC §5)."""

    TDS_LESO_BSC = "tds-leso-bsc"  # the paper's proposed controller, Eq. 46 + TDs + LESO
    LESO_BSC = "leso-bsc"  # LESO + Eq. 46, derivatives by Eq. 26 / backward difference
    BSC = "bsc"  # baseline Eq. 34: measured velocities, nominal model, backward differences


def _positive(name: str, value: float) -> None:
    if not value > 0.0:
        raise ParameterError(name, value, "a positive number")


@dataclass(frozen=True, slots=True)
class BacksteppingGains:
    """Backstepping gains k1..k8 (paper Sec. 4, Eqs. 24 and 46)."""

    k1: float = 1.0  # [s] x̄ coupling, Eq. 17
    k2: float = 2.0  # [1/s] x̄ convergence, Eq. 24a
    k3: float = 1.0  # [-] heading/cross-track weight, Eq. 24b
    k4: float = 5.0  # [rad/s] heading convergence, Eq. 24b
    k5: float = 2.0  # [1/s] heave position gain, Eq. 24c
    k6: float = 4.0  # [1/s] surge velocity gain, Eq. 46a
    k7: float = 10.0  # [1/s] yaw-rate gain, Eq. 46b
    k8: float = 2.0  # [1/s] heave velocity gain, Eq. 46c

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8"):
            _positive(name, getattr(self, name))


@dataclass(frozen=True, slots=True)
class NominalModel:
    """The controller's nominal plant model (SPEC §1): input gains and damping."""

    a1: float = -1.92  # [1/s] surge linear damping
    a2: float = -7.68  # [1/m] surge quadratic damping
    a3: float = 2.4  # [(m/s²)/N] surge input gain
    b1: float = -2.4  # [1/s] yaw linear damping
    b2: float = -11.6  # [1/rad] yaw quadratic damping
    b3: float = 476.2  # [(rad/s²)/(N·m)] yaw input gain
    c1: float = -2.24  # [1/s] heave linear damping
    c2: float = -8.96  # [1/m] heave quadratic damping
    c3: float = 2.8  # [(m/s²)/N] heave input gain

    def __post_init__(self) -> None:
        for name in ("a3", "b3", "c3"):
            _positive(name, getattr(self, name))


@dataclass(frozen=True, slots=True)
class LesoChannel:
    """One channel of the LESO, Gao's bandwidth parametrization (SPEC §7, Eq. 44)."""

    omega0: float  # [rad/s] observer bandwidth
    b: float  # input gain of the channel (a3, b3 or c3)
    T: float = CONTROL_PERIOD_S  # [s] observer step

    def __post_init__(self) -> None:
        _positive("omega0", self.omega0)
        _positive("b", self.b)
        _positive("T", self.T)
        # Forward Euler of the LESO is stable for ω0 T < 2 (eigenvalues 1 - ω0 T, triple).
        if self.omega0 * self.T >= 2.0:
            raise ParameterError("omega0", self.omega0, f"omega0 * T < 2 (T = {self.T} s)")

    @property
    def beta1(self) -> float:
        """β1 = 3 ω0 [1/s]."""
        return 3.0 * self.omega0

    @property
    def beta2(self) -> float:
        """β2 = 3 ω0² [1/s²]."""
        return 3.0 * self.omega0 * self.omega0

    @property
    def beta3(self) -> float:
        """β3 = ω0³ [1/s³]."""
        return self.omega0 * self.omega0 * self.omega0


@dataclass(frozen=True, slots=True)
class TdParams:
    """Tracking differentiator with Han's fhan (SPEC §6, Eqs. 36-39)."""

    R: float  # [1/s²·unit] speed factor r of fhan
    h0: float  # [s] filter factor
    h: float = 0.01  # [s] integration step
    steps_per_tick: int = 2  # 0.02 s control period / h = 0.01 s

    def __post_init__(self) -> None:
        _positive("R", self.R)
        _positive("h0", self.h0)
        _positive("h", self.h)
        if self.steps_per_tick < 1:
            raise ParameterError("steps_per_tick", self.steps_per_tick, "an integer >= 1")


@dataclass(frozen=True, slots=True)
class TauBounds:
    """Controller output bounds (paper Sec. 4)."""

    tau_u_max: float = 4.0  # [N]
    tau_w_max: float = 4.0  # [N]
    tau_r_max: float = 0.5  # [N·m]

    def __post_init__(self) -> None:
        for name in ("tau_u_max", "tau_w_max", "tau_r_max"):
            _positive(name, getattr(self, name))


def _leso_u() -> LesoChannel:
    return LesoChannel(omega0=35.0, b=2.4)


def _leso_r() -> LesoChannel:
    return LesoChannel(omega0=24.0, b=476.2)


def _leso_w() -> LesoChannel:
    return LesoChannel(omega0=30.0, b=2.8)


def _td_u() -> TdParams:
    return TdParams(R=10.0, h0=0.08)


def _td_r() -> TdParams:
    return TdParams(R=10.0, h0=0.06)


@dataclass(frozen=True, slots=True)
class ControllerParams:
    """Everything the control law needs, with the paper's values as defaults."""

    kind: ControllerKind = ControllerKind.TDS_LESO_BSC
    gains: BacksteppingGains = field(default_factory=BacksteppingGains)
    model: NominalModel = field(default_factory=NominalModel)
    leso_u: LesoChannel = field(default_factory=_leso_u)  # surge, ω0 = 35
    leso_r: LesoChannel = field(default_factory=_leso_r)  # yaw, ω0 = 24
    leso_w: LesoChannel = field(default_factory=_leso_w)  # heave, ω0 = 30
    td_u: TdParams = field(default_factory=_td_u)  # TD of u_d: R0 = 10, h0 = 0.08
    td_r: TdParams = field(default_factory=_td_r)  # TD of r_d: R1 = 10, h1 = 0.06
    bounds: TauBounds = field(default_factory=TauBounds)
    T: float = CONTROL_PERIOD_S  # [s] control period
