"""The vehicle file's [ardusub] table (which plant thruster each of ArduSub's motors drives,
and its MOT_n_DIRECTION), which every part of the ArduSub profile needs: one check that it is
there."""

from __future__ import annotations

from ...errors import ConfigError
from ...vehicle.params import ArduSubMotors, VehicleParams


def require_ardusub_table(vehicle: VehicleParams) -> ArduSubMotors:
    """The vehicle's [ardusub] table; a ConfigError when the file has none."""
    if vehicle.ardusub is None:
        raise ConfigError("the experiment's vehicle file has no [ardusub] table: ArduSub's motor numbering on it "
                          "is unknown (docs/ardusub.md)")
    return vehicle.ardusub
