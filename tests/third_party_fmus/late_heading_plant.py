"""A PythonFMU (FMI 2.0 co-simulation) plant as third-party plants often come: another
BlueROV2 parameter set (10 % more added mass, 20 % more damping than ours), a position and a
heading as its only start parameters (it starts level and at rest), and outputs that appear
only after its first doStep: after initialization they still read 0.

`publish_at_init = true` makes the same plant publish its outputs in exitInitializationMode,
the control case: through the master both must give the same run.
"""

import math

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from vehicle_rk4 import VehicleRk4

from sqs_cosim.vehicle.vehicle_file import load_vehicle

OUTPUTS = ("north", "east", "down", "roll", "pitch", "yaw",
           "surge", "sway", "heave", "roll_rate", "pitch_rate", "yaw_rate")
STARTS = ("start_north", "start_east", "start_down", "start_heading")


class LateHeadingPlant(Fmi2Slave):
    author = "sqs-cosim tests"
    description = "BlueROV2 Heavy (another parameter set): position and heading start, outputs after doStep"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = VehicleRk4(load_vehicle().scaled(1.1, 1.2))
        for k in range(1, 9):
            setattr(self, f"thr_{k}", 0.0)
            self.register_variable(Real(f"thr_{k}", causality=Fmi2Causality.input))
        for name in OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        for name in STARTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.publish_at_init = False
        self.register_variable(Boolean("publish_at_init", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        state = np.zeros(12)
        state[:3] = [self.start_north, self.start_east, self.start_down]
        state[5] = self.start_heading
        self.model.state = state
        if self.publish_at_init:
            self._publish()

    def _publish(self):
        for name, value in zip(OUTPUTS, self.model.state):
            setattr(self, name, float(value))

    def do_step(self, current_time, step_size):
        p = self.model.params
        command = np.clip([getattr(self, f"thr_{k}") for k in range(1, 9)], -1.0, 1.0)
        omega = command * p.omega_max_rad_s
        self.model.thrust_n = p.c_th_n_s2 * omega * np.abs(omega)
        self.model.advance(step_size)
        self._publish()
        assert math.isfinite(self.north)
        return True
