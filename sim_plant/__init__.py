"""Simulated TASR plant: 3-DOF dynamics (RK4), disturbances, PWM actuators, sensors.

Knows nothing about links or firmware: it takes τ or 18 PWM pulse widths and the
simulated time in integer microseconds, and gives the true state and sensor readings.
"""

from sim_plant.actuators import ActuatorParams, ActuatorState, thrust_geometry
from sim_plant.disturbances import (
    ConstantCurrent,
    Disturbance,
    Eq48Disturbance,
    GaussMarkov,
    NoDisturbance,
    Sum,
)
from sim_plant.dynamics import PlantState
from sim_plant.errors import PlantError, PlantInputError, PlantParameterError
from sim_plant.params import PlantParams
from sim_plant.plant import Plant, PlantTruth
from sim_plant.sensors import DepthSensor, Imu, PositionFix, SensorParams

__all__ = [
    "ActuatorParams",
    "ActuatorState",
    "ConstantCurrent",
    "DepthSensor",
    "Disturbance",
    "Eq48Disturbance",
    "GaussMarkov",
    "Imu",
    "NoDisturbance",
    "Plant",
    "PlantError",
    "PlantInputError",
    "PlantParameterError",
    "PlantParams",
    "PlantState",
    "PlantTruth",
    "PositionFix",
    "SensorParams",
    "Sum",
    "thrust_geometry",
]
