"""degree_newton_plant.py declaring no units: the same variables, in degrees, deg/s and
newtons, with no unit in its modelDescription (how PythonFMU plants usually come). `fmu check`
warns of it; through a mapping that does not state the units, the run goes wrong."""

from degree_newton_plant import DegreeNewtonPlant
from pythonfmu3 import Fmi3Slave


class DegreeNewtonUnitlessPlant(DegreeNewtonPlant, Fmi3Slave):
    description = "BlueROV2 Heavy in degrees, thrust in N, thrusters 2, 5, 7 reversed; no units declared"
    declare_units = False
