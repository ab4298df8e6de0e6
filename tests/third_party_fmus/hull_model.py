"""A pythonfmu3 (FMI 3.0 co-simulation) hull model, the other half of the SSP system: the
generalized force on the body (X, Y, Z in N; K, M, N in N.m, body FRD) in, the vehicle's
rigid-body and hydrodynamic model (sqs_cosim.vehicle.dynamics, RK4 at 1 ms, as our plant)
integrated over each step with the force held, the NED/FRD state out; its twelve start
values are parameters."""

import numpy as np
from pythonfmu3 import Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability
from vehicle_rk4 import VehicleRk4

FORCES = ("force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z")
STATE = ("north", "east", "down", "roll", "pitch", "yaw", "surge", "sway", "heave", "p", "q", "r")


class HullModel(Fmi3Slave):
    author = "sqs-cosim tests"
    description = "BlueROV2 Heavy hull: body forces to NED/FRD state"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = VehicleRk4()
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        for name in FORCES:
            setattr(self, name, 0.0)
            self.register_variable(Float64(name, causality=Fmi3Causality.input, start=0.0))
        for name in STATE:
            setattr(self, name, 0.0)
            self.register_variable(Float64(name, causality=Fmi3Causality.output))
            setattr(self, f"init_{name}", 0.0)
            self.register_variable(Float64(f"init_{name}", causality=Fmi3Causality.parameter,
                                           variability=Fmi3Variability.fixed, start=0.0))

    def exit_initialization_mode(self):
        self.model.state = np.array([getattr(self, f"init_{name}") for name in STATE], dtype=float)
        self._publish()

    def _publish(self):
        for name, value in zip(STATE, self.model.state):
            setattr(self, name, float(value))

    def do_step(self, current_time, step_size):
        self.model.tau = np.array([getattr(self, name) for name in FORCES])
        self.model.advance(step_size)
        self.time = current_time + step_size
        self._publish()
        return True
