"""A PythonFMU (FMI 2.0 co-simulation) vehicle plant in another team's conventions: position
in ENU, attitude as 3-2-1 Euler angles of an FLU body in ENU, body velocities in FLU, one
thrust input per thruster in newtons, the ocean current in ENU, and its own variable names.

Inside it integrates the same model as our plant (NED/FRD, sqs_cosim.vehicle.dynamics, RK4
at 1 ms) and converts at its boundary with the closed forms written out here, independently
of sqs_cosim's conversion functions, so a mapped run tests those conversions.
"""

import math

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from vehicle_rk4 import VehicleRk4

STATE = ("pos_e", "pos_n", "pos_u", "roll", "pitch", "yaw",
         "vel_fwd", "vel_left", "vel_up", "rate_fwd", "rate_left", "rate_up")


class EnuFluNewtonPlant(Fmi2Slave):
    author = "sqs-cosim tests"
    description = "BlueROV2 Heavy in ENU/FLU with thrust inputs in N"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = VehicleRk4()
        for k in range(1, 9):
            setattr(self, f"prop_force_{k}", 0.0)
            self.register_variable(Real(f"prop_force_{k}", causality=Fmi2Causality.input))
        for axis in ("e", "n", "u"):
            setattr(self, f"water_{axis}", 0.0)
            self.register_variable(Real(f"water_{axis}", causality=Fmi2Causality.input))
        for name in STATE:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output))
            setattr(self, f"start_{name}", 0.0)
            self.register_variable(Real(f"start_{name}", causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        s = [getattr(self, f"start_{n}") for n in STATE]
        # ENU -> NED: (n, e, d) = (y, x, -z); FLU -> FRD: (x, -y, -z); yaw_ned = pi/2 - yaw_enu.
        eta = [s[1], s[0], -s[2], s[3], -s[4], math.pi / 2 - s[5]]
        nu = [s[6], -s[7], -s[8], s[9], -s[10], -s[11]]
        self.model.state = np.array(eta + nu, dtype=float)
        self._publish()

    def _publish(self):
        x = self.model.state
        out = (x[1], x[0], -x[2], x[3], -x[4], math.pi / 2 - x[5],
               x[6], -x[7], -x[8], x[9], -x[10], -x[11])
        for name, value in zip(STATE, out):
            setattr(self, name, float(value))

    def do_step(self, current_time, step_size):
        self.model.thrust_n = np.array([getattr(self, f"prop_force_{k}") for k in range(1, 9)])
        self.model.current_ned = np.array([self.water_n, self.water_e, -self.water_u])
        self.model.advance(step_size)
        self._publish()
        return True
