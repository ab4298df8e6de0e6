"""A pythonfmu3 (FMI 3.0 co-simulation) vehicle plant in yet other conventions: NED world,
attitude as a quaternion whose variables come in x, y, z, w order, velocities and angular
velocity in the world (NED) frame, and propeller speeds in rpm as thruster inputs.

Same physics as our plant (sqs_cosim.vehicle.dynamics under RK4 at 1 ms); the boundary
conversions are written out here independently of sqs_cosim's conversion functions.
"""

import math

import numpy as np
from pythonfmu3 import Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability
from vehicle_rk4 import VehicleRk4

OUTPUTS = ("north", "east", "down", "att_x", "att_y", "att_z", "att_w",
           "vel_north", "vel_east", "vel_down", "omega_north", "omega_east", "omega_down")
STARTS = OUTPUTS  # the start parameters are init_<output>


def rotation(phi, theta, psi):
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    return np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                     [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                     [-st, ct * sf, ct * cf]])


class NedQuaternionRpmPlant(Fmi3Slave):
    author = "sqs-cosim tests"
    description = "BlueROV2 Heavy with quaternion attitude, world-frame velocities, rpm inputs"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = VehicleRk4()
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        for k in range(1, 9):
            setattr(self, f"rpm_{k}", 0.0)
            self.register_variable(Float64(f"rpm_{k}", causality=Fmi3Causality.input, start=0.0))
        for name in OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Float64(name, causality=Fmi3Causality.output))
            setattr(self, f"init_{name}", 1.0 if name == "att_w" else 0.0)
            self.register_variable(Float64(f"init_{name}", causality=Fmi3Causality.parameter,
                                           variability=Fmi3Variability.fixed, start=getattr(self, f"init_{name}")))

    def exit_initialization_mode(self):
        s = {n: getattr(self, f"init_{n}") for n in OUTPUTS}
        w, x, y, z = s["att_w"], s["att_x"], s["att_y"], s["att_z"]
        phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        theta = math.asin(max(-1.0, min(1.0, 2 * (w * y - x * z))))
        psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        R = rotation(phi, theta, psi)
        v = R.T @ np.array([s["vel_north"], s["vel_east"], s["vel_down"]])
        omega = R.T @ np.array([s["omega_north"], s["omega_east"], s["omega_down"]])
        self.model.state = np.array([s["north"], s["east"], s["down"], phi, theta, psi, *v, *omega])
        self._publish()

    def _publish(self):
        x = self.model.state
        phi, theta, psi = x[3:6]
        c1, s1, c2, s2, c3, s3 = (math.cos(psi / 2), math.sin(psi / 2), math.cos(theta / 2),
                                  math.sin(theta / 2), math.cos(phi / 2), math.sin(phi / 2))
        q = [c1 * c2 * c3 + s1 * s2 * s3, c1 * c2 * s3 - s1 * s2 * c3,
             c1 * s2 * c3 + s1 * c2 * s3, s1 * c2 * c3 - c1 * s2 * s3]
        R = rotation(phi, theta, psi)
        values = dict(north=x[0], east=x[1], down=x[2], att_w=q[0], att_x=q[1], att_y=q[2], att_z=q[3])
        values.update(zip(("vel_north", "vel_east", "vel_down"), R @ x[6:9]))
        values.update(zip(("omega_north", "omega_east", "omega_down"), R @ x[9:12]))
        for name, value in values.items():
            setattr(self, name, float(value))

    def do_step(self, current_time, step_size):
        p = self.model.params
        omega = np.array([getattr(self, f"rpm_{k}") for k in range(1, 9)]) * (2 * math.pi / 60)
        self.model.thrust_n = p.c_th_n_s2 * omega * np.abs(omega)
        self.model.advance(step_size)
        self.time = current_time + step_size
        self._publish()
        return True
