"""A PythonFMU (FMI 2.0 co-simulation) thruster model, one half of an SSP system whose
composition is our plant: eight normalized commands in; the thrust of each thruster (the
curve F = c_th Omega |Omega|, Omega = clip(command) omega_max) and the generalized force they
make through the configuration matrix (X, Y, Z in N; K, M, N in N.m, body FRD) out.
Memoryless: its outputs at the end of a step are those of the commands held over it."""

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Real

from sqs_cosim.vehicle.vehicle_file import load_vehicle

FORCES = ("force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z")


class ThrusterModel(Fmi2Slave):
    author = "sqs-cosim tests"
    description = "Eight BlueROV2 Heavy thrusters: commands to thrusts and body forces"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.params = load_vehicle()
        for k in range(1, 9):
            setattr(self, f"cmd_{k}", 0.0)
            self.register_variable(Real(f"cmd_{k}", causality=Fmi2Causality.input))
        for k in range(1, 9):
            setattr(self, f"thrust_{k}", 0.0)
            self.register_variable(Real(f"thrust_{k}", causality=Fmi2Causality.output))
        for name in FORCES:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def _publish(self):
        p = self.params
        omega = np.clip([getattr(self, f"cmd_{k}") for k in range(1, 9)], -1.0, 1.0) * p.omega_max_rad_s
        thrust = p.c_th_n_s2 * omega * np.abs(omega)
        for k, value in enumerate(thrust, start=1):
            setattr(self, f"thrust_{k}", float(value))
        for name, value in zip(FORCES, p.configuration @ thrust):
            setattr(self, name, float(value))

    def exit_initialization_mode(self):
        self._publish()

    def do_step(self, current_time, step_size):
        self._publish()
        return True
