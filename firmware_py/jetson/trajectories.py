"""Reference trajectories of the Jetson planner (SPEC §2, Eqs. 47, 49).

Every trajectory is a frozen, validated dataclass with ``sample(t_us) -> Reference``. The
samples are closed-form: the path (x_r, y_r, z_r)(t) and its derivatives are written out,
nothing is differentiated numerically. The reference is the one a vehicle WITHOUT SWAY can
follow (SPEC §2):

    u_ref = sqrt(ẋ_r² + ẏ_r²)          θ_ref = atan2(ẏ_r, ẋ_r), continuous (unwrapped)
    r_ref = (ẋ_r ÿ_r − ẏ_r ẍ_r) / u_ref²     w_ref = ż_r
    u̇_ref = (ẋ_r ẍ_r + ẏ_r ÿ_r) / u_ref     ẇ_ref = z̈_r

Piecewise-linear paths (raster scan, waypoints) turn on the spot: θ_ref steps at a corner
and the velocity steps with it; the impulses of r_ref, u̇_ref at the corner are not
represented (r_ref = 0 on every leg). A sample AT a corner time belongs to the leg that
starts there; after the last point the reference holds that point with u_ref = 0 and the
last heading. Time is integer microseconds since the start of the run (t_us ≥ 0).
"""

from __future__ import annotations

import bisect
import itertools
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar, Protocol, TypeAlias, cast, runtime_checkable

from firmware_py.errors import ParameterError, TrajectoryError
from firmware_py.signals import Reference

Point: TypeAlias = tuple[float, float, float]  # (x [m], y [m], z [m]), z up
Pose: TypeAlias = tuple[float, float, float, float]  # (x [m], y [m], z [m], θ [rad])

US_PER_S = 1_000_000  # [µs/s]
TWO_PI = 2.0 * math.pi  # [rad]
MIN_LEG_LENGTH_M = 1e-6  # [m] shorter legs are refused; a shorter horizontal run is vertical
HOVER_DEFAULT_DURATION_S = 60.0  # [s] holding window of a Hover run unless told otherwise

_ZERO3: Point = (0.0, 0.0, 0.0)


def wrap_to_pi(angle_rad: float) -> float:
    """Wrap an angle to (−π, π] [rad] (the convention of the firmware's θ_e wrap)."""
    wrapped = math.remainder(angle_rad, TWO_PI)
    if wrapped <= -math.pi:
        wrapped += TWO_PI
    return wrapped


def unwrap_heading(previous_rad: float, heading_rad: float) -> float:
    """The angle equal to ``heading_rad`` mod 2π that is nearest to ``previous_rad``.

    The turn from ``previous_rad`` is taken the short way, wrapped to (−π, π]: an exact
    reversal turns by +π (counter-clockwise).
    """
    return previous_rad + wrap_to_pi(heading_rad - previous_rad)


def seconds_from_us(t_us: int) -> float:
    """Validate a sample time [µs] (an integer ≥ 0) and return it in seconds."""
    if isinstance(t_us, bool) or not isinstance(t_us, numbers.Integral):
        raise ParameterError("t_us", t_us, "an integer time in microseconds >= 0")
    if t_us < 0:
        raise ParameterError("t_us", t_us, "an integer time in microseconds >= 0")
    return int(t_us) / US_PER_S


def _real(name: str, value: object, allowed: str) -> float:
    """``value`` as a finite float, or ParameterError naming ``name`` and ``allowed``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(name, value, allowed)
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(name, value, allowed)
    return number


def _finite(name: str, value: object, unit: str) -> float:
    return _real(name, value, f"a finite number [{unit}]")


def _positive(name: str, value: object, unit: str) -> float:
    number = _real(name, value, f"a finite number > 0 [{unit}]")
    if number <= 0.0:
        raise ParameterError(name, value, f"a finite number > 0 [{unit}]")
    return number


def _point(name: str, value: object) -> Point:
    allowed = "a sequence of 3 finite numbers (x, y, z) [m]"
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or len(value) != 3:
        raise ParameterError(name, value, allowed)
    x, y, z = (_real(name, c, allowed) for c in value)
    return (x, y, z)


@runtime_checkable
class Trajectory(Protocol):
    """What the planner needs of a trajectory."""

    @property
    def default_duration_s(self) -> float:
        """Run length [s] used unless the scenario gives one."""
        ...

    @property
    def initial_pose(self) -> Pose:
        """Where the robot starts a run (x [m], y [m], z [m], θ [rad])."""
        ...

    def sample(self, t_us: int) -> Reference:
        """The reference valid at ``t_us`` [µs since the start of the run]."""
        ...


# --- Helix and the paper's spiral (Eq. 47) ------------------------------------------------


@dataclass(frozen=True, slots=True)
class Helix:
    """A circular helix flown at constant speed.

        x_r = c_x + R cos(ω t + φ)     y_r = c_y + R sin(ω t + φ)     z_r = c_z + v_z t
        ω = d · 2π / T                 (d = +1 counter-clockwise, −1 clockwise)

    so u_ref = 2πR/T, θ_ref = θ₀ + ω t with θ₀ = wrap(φ + d π/2) ∈ (−π, π],
    r_ref = ω, w_ref = v_z, and u̇_ref = ṙ_ref = ẇ_ref = 0.
    The paper's spiral (Eq. 47) is ``Helix(2, 30, -0.1, phase_rad=-π/2)``.
    """

    radius_m: float  # [m] R
    period_s: float  # [s] T, time of one turn
    climb_m_s: float  # [m/s] v_z = ż_r (z up: negative dives)
    center: Sequence[float] = _ZERO3  # [m] (c_x, c_y, c_z): circle centre, z_r at t = 0
    phase_rad: float = 0.0  # [rad] φ, polar angle of the start point about the centre
    direction: int = 1  # [-] d: +1 counter-clockwise, −1 clockwise (seen from above)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius_m", _positive("radius_m", self.radius_m, "m"))
        object.__setattr__(self, "period_s", _positive("period_s", self.period_s, "s"))
        object.__setattr__(self, "climb_m_s", _finite("climb_m_s", self.climb_m_s, "m/s"))
        object.__setattr__(self, "center", _point("center", self.center))
        object.__setattr__(self, "phase_rad", _finite("phase_rad", self.phase_rad, "rad"))
        direction: object = self.direction
        if isinstance(direction, bool) or direction not in (1, -1):
            raise ParameterError("direction", direction, "+1 (counter-clockwise) or -1 (clockwise)")
        object.__setattr__(self, "direction", int(direction))

    @property
    def omega_rad_s(self) -> float:
        """ω = d · 2π / T [rad/s]: the polar rate, equal to r_ref."""
        return self.direction * TWO_PI / self.period_s

    @property
    def speed_m_s(self) -> float:
        """u_ref = R |ω| = 2πR / T [m/s]."""
        return TWO_PI * self.radius_m / self.period_s

    @property
    def theta0_rad(self) -> float:
        """θ_ref(0) = wrap(φ + d π/2) ∈ (−π, π] [rad]: the tangent heading at t = 0."""
        return wrap_to_pi(self.phase_rad + self.direction * (math.pi / 2.0))

    @property
    def default_duration_s(self) -> float:
        """One full turn, T [s]."""
        return self.period_s

    @property
    def initial_pose(self) -> Pose:
        """The reference pose at t = 0 (the robot starts on the path)."""
        ref = self.sample(0)
        return (ref.x, ref.y, ref.z, ref.theta)

    def sample(self, t_us: int) -> Reference:
        """The helix reference at ``t_us`` [µs]."""
        t = seconds_from_us(t_us)
        omega = self.omega_rad_s
        radius = self.radius_m
        cos_a = math.cos(omega * t + self.phase_rad)
        sin_a = math.sin(omega * t + self.phase_rad)
        cx, cy, cz = self.center
        return Reference(
            t_us=int(t_us),
            x=cx + radius * cos_a,
            y=cy + radius * sin_a,
            z=cz + self.climb_m_s * t,
            vx=-radius * omega * sin_a,
            vy=radius * omega * cos_a,
            vz=self.climb_m_s,
            ax=-radius * omega * omega * cos_a,
            ay=-radius * omega * omega * sin_a,
            az=0.0,
            theta=self.theta0_rad + omega * t,  # atan2(ẏ_r, ẋ_r), unwrapped
            u=self.speed_m_s,  # sqrt(ẋ_r² + ẏ_r²) = R|ω|
            r=omega,  # (ẋ_r ÿ_r − ẏ_r ẍ_r)/u_ref² = R²ω³/(R²ω²)
            w=self.climb_m_s,  # ż_r
            u_dot=0.0,  # ẋ_r ẍ_r + ẏ_r ÿ_r = 0 on a circle
            r_dot=0.0,  # ω constant
            w_dot=0.0,  # z̈_r
        )


SPIRAL_RADIUS_M = 2.0  # [m] Eq. 47
SPIRAL_PERIOD_S = 30.0  # [s] Eq. 47: angular rate π/15 rad/s
SPIRAL_CLIMB_M_S = -0.1  # [m/s] Eq. 47: z_r = −0.1 t (diving)
SPIRAL_PHASE_RAD = -math.pi / 2.0  # [rad] Eq. 47
SPIRAL_DURATION_S = 100.0  # [s] the paper gives no run length (SPEC §2)

_SPIRAL_HELIX = Helix(
    radius_m=SPIRAL_RADIUS_M,
    period_s=SPIRAL_PERIOD_S,
    climb_m_s=SPIRAL_CLIMB_M_S,
    phase_rad=SPIRAL_PHASE_RAD,
)


@dataclass(frozen=True, slots=True)
class Spiral:
    """The paper's spiral, Eq. 47:

        x_r = 2 cos(πt/15 − π/2)     y_r = 2 sin(πt/15 − π/2)     z_r = −0.1 t

    u_ref = 2π/15 m/s, θ_ref = πt/15 (θ_ref(0) = 0, growing past 2π without wrapping),
    r_ref = π/15 rad/s, w_ref = −0.1 m/s. The paper starts the robot at
    x = 0, y = −1.5, z = 0, θ = π/4 (0.5 m and π/4 off the path).
    """

    paper_initial_pose: ClassVar[Pose] = (0.0, -1.5, 0.0, math.pi / 4.0)

    @property
    def helix(self) -> Helix:
        """The same path as a :class:`Helix`."""
        return _SPIRAL_HELIX

    @property
    def default_duration_s(self) -> float:
        """100 s (the paper does not state its run length)."""
        return SPIRAL_DURATION_S

    @property
    def initial_pose(self) -> Pose:
        """The paper's start state (x, y, z, θ) = (0, −1.5, 0, π/4)."""
        return self.paper_initial_pose

    def sample(self, t_us: int) -> Reference:
        """The Eq. 47 reference at ``t_us`` [µs]."""
        return _SPIRAL_HELIX.sample(t_us)


# --- piecewise-linear paths: raster scan (Eq. 49) and waypoints ----------------------------


@dataclass(frozen=True, slots=True)
class _Segment:
    """One straight leg (or a hold): p(t) = origin + velocity · (t − t_origin)."""

    t_start_s: float  # [s] the segment covers [t_start_s, next segment's t_start_s)
    t_origin_s: float  # [s] time at which the path is at ``origin``
    origin: Point  # [m]
    velocity: Point  # [m/s] (ẋ_r, ẏ_r, ż_r), constant on the leg
    theta_rad: float  # [rad] θ_ref held on the leg, unwrapped
    u_m_s: float  # [m/s] u_ref: horizontal speed, 0 on vertical legs and holds

    def position(self, t_s: float) -> Point:
        dt = t_s - self.t_origin_s
        ox, oy, oz = self.origin
        vx, vy, vz = self.velocity
        return (ox + vx * dt, oy + vy * dt, oz + vz * dt)

    def reference(self, t_us: int, t_s: float) -> Reference:
        x, y, z = self.position(t_s)
        vx, vy, vz = self.velocity
        return Reference(
            t_us=t_us,
            x=x,
            y=y,
            z=z,
            vx=vx,
            vy=vy,
            vz=vz,
            ax=0.0,
            ay=0.0,
            az=0.0,
            theta=self.theta_rad,
            u=self.u_m_s,
            r=0.0,  # straight leg: ẋ_r ÿ_r − ẏ_r ẍ_r = 0
            w=vz,
            u_dot=0.0,
            r_dot=0.0,
            w_dot=0.0,
        )


def _hold(t_start_s: float, point: Point, theta_rad: float) -> _Segment:
    return _Segment(t_start_s, t_start_s, point, _ZERO3, theta_rad, 0.0)


def _sample_segments(
    segments: tuple[_Segment, ...], starts_s: tuple[float, ...], t_us: int
) -> Reference:
    t_s = seconds_from_us(t_us)
    # bisect_right: a time equal to a segment's start belongs to that segment.
    index = max(bisect.bisect_right(starts_s, t_s) - 1, 0)
    return segments[index].reference(int(t_us), t_s)


RASTER_SPEED_M_S = 0.5  # [m/s] Eq. 49, horizontal speed on every leg
RASTER_CLIMB_M_S = 0.1  # [m/s] Eq. 49: z_r = 0.1 t − 30 (rising)
RASTER_END_S = 220.0  # [s] end of the last leg of Eq. 49
# Eq. 49 in intercept form [x_r, y_r, z_r] = c + v t, valid from t_start to the next t_start.
_RASTER_LEGS: tuple[tuple[float, Point, Point], ...] = (
    # t_start [s], c [m], v [m/s]
    (0.0, (0.0, 0.0, -30.0), (0.5, 0.0, 0.1)),  # (0, 60]:    [0.5t, 0]
    (60.0, (30.0, -30.0, -30.0), (0.0, 0.5, 0.1)),  # (60, 80]:   [30, 0.5t − 30]
    (80.0, (70.0, 10.0, -30.0), (-0.5, 0.0, 0.1)),  # (80, 140]:  [70 − 0.5t, 10]
    (140.0, (0.0, -60.0, -30.0), (0.0, 0.5, 0.1)),  # (140, 160]: [0, 0.5t − 60]
    (160.0, (-80.0, 20.0, -30.0), (0.5, 0.0, 0.1)),  # (160, 220]: [0.5t − 80, 20]
)


def _raster_segments() -> tuple[_Segment, ...]:
    segments: list[_Segment] = []
    theta = 0.0  # [rad] heading of leg 1, atan2(0, 0.5)
    for t_start, origin, velocity in _RASTER_LEGS:
        vx, vy, _ = velocity
        theta = unwrap_heading(theta, math.atan2(vy, vx))  # 0 → π/2 → π → π/2 → 0
        segments.append(_Segment(t_start, 0.0, origin, velocity, theta, math.hypot(vx, vy)))
    segments.append(_hold(RASTER_END_S, segments[-1].position(RASTER_END_S), theta))
    return tuple(segments)


_RASTER_SEGMENTS = _raster_segments()
_RASTER_STARTS = tuple(s.t_start_s for s in _RASTER_SEGMENTS)


@dataclass(frozen=True, slots=True)
class RasterScan:
    """The paper's raster scan, Eq. 49: five straight legs at 0.5 m/s, z_r = 0.1 t − 30.

    θ_ref = 0, π/2, π, π/2, 0 on the legs (unwrapped, never −π), r_ref = 0,
    u_ref = 0.5 m/s, w_ref = +0.1 m/s. A sample at a corner time (60, 80, 140, 160 s)
    belongs to the leg that starts there (the paper's intervals are closed on the right,
    but the position is continuous and only the heading and velocity step); t = 0 is
    leg 1. From 220 s on the reference holds the end point (30, 20, −8) with all rates
    zero and θ_ref = 0. The paper starts the robot at [0, −1.5, −25, π/4] (5 m off in z).
    """

    paper_initial_pose: ClassVar[Pose] = (0.0, -1.5, -25.0, math.pi / 4.0)
    corner_times_s: ClassVar[tuple[float, ...]] = (60.0, 80.0, 140.0, 160.0)

    @property
    def default_duration_s(self) -> float:
        """220 s, the end of the last leg."""
        return RASTER_END_S

    @property
    def initial_pose(self) -> Pose:
        """The paper's start state (x, y, z, θ) = (0, −1.5, −25, π/4)."""
        return self.paper_initial_pose

    def sample(self, t_us: int) -> Reference:
        """The Eq. 49 reference at ``t_us`` [µs]."""
        return _sample_segments(_RASTER_SEGMENTS, _RASTER_STARTS, t_us)


@dataclass(frozen=True, slots=True)
class Waypoints:
    """A polyline through ``points`` flown at a constant 3D speed along each leg.

    Leg k runs from points[k] to points[k+1] in |Δp| / speed seconds with velocity
    speed · Δp / |Δp|, so u_ref = speed · |Δp_xy| / |Δp| and w_ref = speed · Δz / |Δp|.
    θ_ref is the leg's horizontal heading, each turn taken the short way (unwrapped,
    wrapped to (−π, π]: an exact reversal turns +π). A purely vertical leg (horizontal
    run < 1 µm) has u_ref = 0 and keeps the previous heading. Before ``start_time_s`` the
    reference holds points[0]; from the arrival at the last point it holds that point;
    both holds have u_ref = w_ref = 0. A sample at a corner time belongs to the next leg.
    """

    points: Sequence[Sequence[float]]  # [m] ≥ 2 distinct (x, y, z), kept as tuples
    speed_m_s: float  # [m/s] speed along each leg (3D)
    start_time_s: float = 0.0  # [s] departure from points[0]
    initial_theta_rad: float | None = None  # [rad] heading before the first horizontal leg
    _segments: tuple[_Segment, ...] = field(init=False, repr=False, compare=False)
    _starts_s: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        raw: object = self.points
        if isinstance(raw, str | bytes) or not isinstance(raw, Sequence) or len(raw) < 2:
            raise ParameterError("points", raw, "a sequence of at least 2 (x, y, z) points [m]")
        points = tuple(_point(f"points[{i}]", p) for i, p in enumerate(raw))
        speed = _positive("speed_m_s", self.speed_m_s, "m/s")
        start = _real("start_time_s", self.start_time_s, "a finite number >= 0 [s]")
        if start < 0.0:
            raise ParameterError("start_time_s", self.start_time_s, "a finite number >= 0 [s]")
        theta0 = self.initial_theta_rad
        if theta0 is not None:
            theta0 = _finite("initial_theta_rad", theta0, "rad")
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "speed_m_s", speed)
        object.__setattr__(self, "start_time_s", start)
        object.__setattr__(self, "initial_theta_rad", theta0)
        segments = _waypoint_segments(points, speed, start, theta0)
        object.__setattr__(self, "_segments", segments)
        object.__setattr__(self, "_starts_s", tuple(s.t_start_s for s in segments))

    @property
    def end_time_s(self) -> float:
        """Arrival time at the last point [s]."""
        return self._segments[-1].t_start_s

    @property
    def corner_times_s(self) -> tuple[float, ...]:
        """Arrival times at the inner points [s] (where θ_ref and the velocity step)."""
        first_leg = 1 if self.start_time_s > 0.0 else 0
        return self._starts_s[first_leg + 1 : -1]

    @property
    def default_duration_s(self) -> float:
        """Until the arrival at the last point, ``end_time_s`` [s]."""
        return self.end_time_s

    @property
    def initial_pose(self) -> Pose:
        """The reference pose at t = 0: points[0] with the first heading."""
        ref = self.sample(0)
        return (ref.x, ref.y, ref.z, ref.theta)

    def sample(self, t_us: int) -> Reference:
        """The polyline reference at ``t_us`` [µs]."""
        return _sample_segments(self._segments, self._starts_s, t_us)


def _waypoint_segments(
    points: tuple[Point, ...], speed: float, start_s: float, theta0: float | None
) -> tuple[_Segment, ...]:
    deltas = [(q[0] - p[0], q[1] - p[1], q[2] - p[2]) for p, q in itertools.pairwise(points)]
    for k, (dx, dy, dz) in enumerate(deltas):
        if math.sqrt(dx * dx + dy * dy + dz * dz) < MIN_LEG_LENGTH_M:
            raise ParameterError(
                f"points[{k + 1}]",
                points[k + 1],
                f"a point at least {MIN_LEG_LENGTH_M} m from points[{k}] = {points[k]} "
                "(zero-length leg)",
            )
    if theta0 is None:
        horizontal = [d for d in deltas if math.hypot(d[0], d[1]) >= MIN_LEG_LENGTH_M]
        if not horizontal:
            raise ParameterError(
                "initial_theta_rad",
                None,
                "a finite heading [rad] when no leg moves horizontally (θ_ref is undefined)",
            )
        theta0 = math.atan2(horizontal[0][1], horizontal[0][0])
    segments: list[_Segment] = []
    if start_s > 0.0:
        segments.append(_hold(0.0, points[0], theta0))
    theta = theta0
    t_s = start_s
    for k, (dx, dy, dz) in enumerate(deltas):
        length = math.sqrt(dx * dx + dy * dy + dz * dz)  # [m]
        gain = speed / length  # [1/s]
        velocity = (dx * gain, dy * gain, dz * gain)
        if math.hypot(dx, dy) >= MIN_LEG_LENGTH_M:
            theta = unwrap_heading(theta, math.atan2(dy, dx))
            u = math.hypot(velocity[0], velocity[1])
        else:
            u = 0.0  # vertical leg: no heading to follow, θ_ref held
        segments.append(_Segment(t_s, t_s, points[k], velocity, theta, u))
        t_s += length / speed
    segments.append(_hold(t_s, points[-1], theta))
    return tuple(segments)


# --- hover -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Hover:
    """Hold one pose: every rate zero, u_ref = 0 (for holding and failsafe tests).

    With u_ref = 0 the y_e and θ_e terms of Eq. 24b lose their u_ref-weighted feedback:
    only k4 sin(θ_e/2) steers the heading, and y_e is not driven to zero (SPEC §4).
    """

    x: float  # [m]
    y: float  # [m]
    z: float  # [m] z up
    theta: float  # [rad] continuous yaw, any value

    def __post_init__(self) -> None:
        for name, unit in (("x", "m"), ("y", "m"), ("z", "m"), ("theta", "rad")):
            object.__setattr__(self, name, _finite(name, getattr(self, name), unit))

    @property
    def default_duration_s(self) -> float:
        """60 s, an arbitrary holding window: give the run length for real tests."""
        return HOVER_DEFAULT_DURATION_S

    @property
    def initial_pose(self) -> Pose:
        """The held pose."""
        return (self.x, self.y, self.z, self.theta)

    def sample(self, t_us: int) -> Reference:
        """The held pose at ``t_us`` [µs]."""
        seconds_from_us(t_us)
        return Reference(
            t_us=int(t_us),
            x=self.x,
            y=self.y,
            z=self.z,
            vx=0.0,
            vy=0.0,
            vz=0.0,
            ax=0.0,
            ay=0.0,
            az=0.0,
            theta=self.theta,
            u=0.0,
            r=0.0,
            w=0.0,
            u_dot=0.0,
            r_dot=0.0,
            w_dot=0.0,
        )


# --- registry ------------------------------------------------------------------------------

TRAJECTORIES: dict[str, type[Trajectory]] = {
    "spiral": Spiral,
    "helix": Helix,
    "raster": RasterScan,
    "waypoints": Waypoints,
    "hover": Hover,
}


def make_trajectory(name: str, **params: Any) -> Trajectory:
    """Build the trajectory registered as ``name`` from keyword parameters.

    Unknown names and unknown parameter keys raise :class:`ParameterError` listing what
    is accepted; missing required parameters raise :class:`TrajectoryError`; values out
    of range raise the trajectory's own :class:`ParameterError`.
    """
    cls = TRAJECTORIES.get(name) if isinstance(name, str) else None
    if cls is None:
        known = ", ".join(repr(k) for k in sorted(TRAJECTORIES))
        raise ParameterError("name", name, f"one of {known}")
    declared = [f for f in fields(cast(Any, cls)) if f.init]
    accepted = [f.name for f in declared]
    for key in sorted(params):
        if key not in accepted:
            allowed = ", ".join(accepted) if accepted else "no parameters"
            raise ParameterError(key, params[key], f"a parameter of {name!r}: {allowed}")
    missing = [
        f.name
        for f in declared
        if f.default is MISSING and f.default_factory is MISSING and f.name not in params
    ]
    if missing:
        raise TrajectoryError(
            f"trajectory {name!r} needs parameter(s) {', '.join(missing)}; "
            f"it accepts {', '.join(accepted)}"
        )
    factory = cast(Callable[..., Trajectory], cls)
    return factory(**params)
