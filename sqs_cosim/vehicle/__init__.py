"""The 6-DOF vehicle model in Fossen's notation: parameters, kinematics, dynamics, thrusters."""
