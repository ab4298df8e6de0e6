"""A pythonfmu3 (FMI 3.0 co-simulation) vehicle plant as a user might write one (issue #23's
worked example): NED/FRD, but its angles in degrees and its rates in deg/s, one thrust input
per thruster in newtons, thrusters 2, 5 and 7 mounted reversed (a positive input pushes the
other way), a compass heading in [0, 360) beside its yaw, and units declared in its
modelDescription (UnitDefinitions with their factors to SI).

Inside it integrates our model (sqs_cosim.vehicle.dynamics, RK4 at 1 ms, through
vehicle_rk4.py), so through a mapping alone its closed loop must be ours to round-off.
`degree_newton_unitless_plant.py` is the same plant declaring no units.
"""

import math

import numpy as np
from pythonfmu3 import Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability
from pythonfmu3.unit import Unit
from vehicle_rk4 import VehicleRk4

REVERSED = (2, 5, 7)  # thrusters mounted backwards
DEG = 180.0 / math.pi
# (output, unit, factor from the model's SI value); the start parameters are init_<output>.
STATE = (("north", "m", 1.0), ("east", "m", 1.0), ("down", "m", 1.0),
         ("roll_deg", "deg", DEG), ("pitch_deg", "deg", DEG), ("yaw_deg", "deg", DEG),
         ("surge_speed", "m/s", 1.0), ("sway_speed", "m/s", 1.0), ("heave_speed", "m/s", 1.0),
         ("roll_rate", "deg/s", DEG), ("pitch_rate", "deg/s", DEG), ("yaw_rate", "deg/s", DEG))
UNITS = (Unit("m", m=1), Unit("m/s", m=1, s=-1), Unit("N", kg=1, m=1, s=-2),
         Unit("deg", rad=1, factor=math.pi / 180.0), Unit("deg/s", rad=1, s=-1, factor=math.pi / 180.0))


class DegreeNewtonPlant(Fmi3Slave):
    author = "sqs-cosim tests"
    description = "BlueROV2 Heavy in degrees, thrust in N, thrusters 2, 5, 7 reversed"
    declare_units = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = VehicleRk4()
        self.time = 0.0
        unit = (lambda name: name) if self.declare_units else (lambda name: None)
        if self.declare_units:
            self.register_units(list(UNITS))
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        for k in range(1, 9):
            setattr(self, f"motor_force_{k}", 0.0)
            self.register_variable(Float64(f"motor_force_{k}", causality=Fmi3Causality.input, start=0.0,
                                           unit=unit("N")))
        for name, symbol, _ in STATE:
            setattr(self, name, 0.0)
            self.register_variable(Float64(name, causality=Fmi3Causality.output, unit=unit(symbol)))
        self.heading_deg = 0.0
        self.register_variable(Float64("heading_deg", causality=Fmi3Causality.output, unit=unit("deg"),
                                       description="compass heading, [0, 360)"))
        for name, symbol, _ in STATE:
            setattr(self, f"init_{name}", 0.0)
            self.register_variable(Float64(f"init_{name}", causality=Fmi3Causality.parameter,
                                           variability=Fmi3Variability.fixed, start=0.0, unit=unit(symbol)))

    def exit_initialization_mode(self):
        self.model.state = np.array([getattr(self, f"init_{name}") / factor for name, _, factor in STATE])
        self._publish()

    def _publish(self):
        for (name, _, factor), value in zip(STATE, self.model.state):
            setattr(self, name, float(value * factor))
        self.heading_deg = float(self.yaw_deg % 360.0)

    def do_step(self, current_time, step_size):
        thrust = np.array([getattr(self, f"motor_force_{k}") for k in range(1, 9)])
        for k in REVERSED:
            thrust[k - 1] = -thrust[k - 1]
        self.model.thrust_n = thrust
        self.model.advance(step_size)
        self.time = current_time + step_size
        self._publish()
        return True
