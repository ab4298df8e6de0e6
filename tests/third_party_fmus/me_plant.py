"""A pythonfmu3 model-exchange-only FMU (FMI 3.0) of the vehicle: twelve continuous states
(NED position, 3-2-1 Euler angles, FRD body velocities) under their own names, normalized
thruster commands in, no event indicators. The host integrates it: sqs-cosim's fixed-step
RK4 at 1 ms, the same scheme as our plant, so the trajectory must match ours to round-off.
"""

import numpy as np
from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3SlaveBase, Fmi3Variability, ModelExchange

from sqs_cosim.vehicle.dynamics import state_derivative
from sqs_cosim.vehicle.vehicle_file import load_vehicle

STATES = ("s_north", "s_east", "s_down", "s_roll", "s_pitch", "s_yaw",
          "s_surge", "s_sway", "s_heave", "s_p", "s_q", "s_r")


class VehicleMe(Fmi3SlaveBase, ModelExchange):
    author = "sqs-cosim tests"
    description = "BlueROV2 Heavy, model exchange only"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.params = load_vehicle()
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        for k in range(1, 9):
            setattr(self, f"cmd{k}", 0.0)
            self.register_variable(Float64(f"cmd{k}", causality=Fmi3Causality.input, start=0.0))
        references = []
        for name in STATES:
            setattr(self, name, 0.0)
            references.append(len(self.vars))
            self.register_variable(Float64(name, causality=Fmi3Causality.output, start=0.0,
                                           variability=Fmi3Variability.continuous, initial=Fmi3Initial.exact))
        for name, reference in zip(STATES, references):
            setattr(self, f"der_{name}", 0.0)
            self.register_variable(Float64(f"der_{name}", causality=Fmi3Causality.local,
                                           variability=Fmi3Variability.continuous, derivative=reference))

    def get_continuous_state_derivatives(self):
        p = self.params
        omega = np.clip([getattr(self, f"cmd{k}") for k in range(1, 9)], -1.0, 1.0) * p.omega_max_rad_s
        tau = p.configuration @ (p.c_th_n_s2 * omega * np.abs(omega))
        state = np.array([getattr(self, n) for n in STATES])
        derivative = state_derivative(p, state, tau)
        for name, value in zip(STATES, derivative):
            setattr(self, f"der_{name}", float(value))
        return derivative.tolist()
