"""The 6-DOF vehicle model in Fossen's notation: parameters and their file, kinematics, dynamics,
thrusters."""
