"""The experiment's `[limits]`: where a run must stop, and the one check of them.

    [limits]
    max_position_error_m = 2.0      # |p_ref - p|, m
    depth_range_m = [0.5, 10.0]     # D of the NED position, m (down positive)
    north_range_m = [-20.0, 20.0]   # N, m: with east_range_m a horizontal geofence
    east_range_m = [-20.0, 20.0]    # E, m

Every key is optional; the ranges are closed intervals in the local NED frame (the EKF origin
on a real vehicle). `crossed_limit` is the check, a pure function of the position, the
reference position and the limits; every place that watches a run calls it (the run skeleton's
loop, `cosim.execution`, on the state it hands the controller; the controller process on each
state it receives: `bridge.controller_link`, `bridge.ardusub.station`), so the two ends of a
lockstep link, given the same numbers, decide the same. A crossing ends the run incomplete
with `LIMIT_REASON` + the description.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .errors import ConfigError

LIMIT_KEYS = ("max_position_error_m", "depth_range_m", "north_range_m", "east_range_m")
LIMIT_REASON = "limit crossed: "  # the outcome's reason: this, then the crossed limit's description
_AXES = (("north", 0, "north_range_m"), ("east", 1, "east_range_m"), ("depth", 2, "depth_range_m"))


@dataclasses.dataclass(frozen=True)
class Limits:
    """The validated [limits] table; None: no such limit."""

    max_position_error_m: float | None = None
    depth_range_m: tuple[float, float] | None = None
    north_range_m: tuple[float, float] | None = None
    east_range_m: tuple[float, float] | None = None

    @property
    def any(self) -> bool:
        return any(getattr(self, key) is not None for key in LIMIT_KEYS)

    def table(self) -> dict[str, Any]:
        """The [limits] table as given (summary.json's `limits`)."""
        return {key: (list(value) if isinstance(value, tuple) else value)
                for key in LIMIT_KEYS if (value := getattr(self, key)) is not None}


NO_LIMITS = Limits()


def _number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


def limits_from_table(table: Any, origin: str) -> Limits:
    """The [limits] table of the experiment file `origin`, checked: a ConfigError in one line
    naming the key and what it must be."""
    if not isinstance(table, dict):
        raise ConfigError(f"{origin}: [limits] must be a table with the keys {', '.join(LIMIT_KEYS)}")
    for key in table:
        if key not in LIMIT_KEYS:
            raise ConfigError(f"{origin}: unknown key 'limits.{key}'; expected one of {', '.join(LIMIT_KEYS)}")
    values: dict[str, Any] = {}
    if "max_position_error_m" in table:
        value = table["max_position_error_m"]
        if not _number(value) or value <= 0:
            raise ConfigError(f"{origin}: 'limits.max_position_error_m' must be a positive number of metres, "
                              f"got {value!r}")
        values["max_position_error_m"] = float(value)
    for _, _, key in _AXES:
        if key not in table:
            continue
        value = table[key]
        if not (isinstance(value, list) and len(value) == 2 and all(_number(v) for v in value)):
            raise ConfigError(f"{origin}: 'limits.{key}' must be [MIN, MAX], two finite numbers of metres, "
                              f"got {value!r}")
        low, high = float(value[0]), float(value[1])
        if not low < high:
            raise ConfigError(f"{origin}: 'limits.{key}' = [{value[0]!r}, {value[1]!r}] must have MIN < MAX")
        values[key] = (low, high)
    return Limits(**values)


def _g(value: float) -> str:
    return f"{value:g}"


def crossed_limit(position_ned_m, reference_ned_m, limits: Limits) -> str | None:
    """The first limit the position crosses, described in one line (what, where, which limit),
    or None inside all of them. position_ned_m, reference_ned_m: [N, E, D] in m (the reference
    at the same instant, for max_position_error_m). A NaN position crosses every limit set."""
    for name, index, key in _AXES:
        bounds = getattr(limits, key)
        if bounds is not None:
            value = float(position_ned_m[index])
            if not bounds[0] <= value <= bounds[1]:
                return f"{name} {value:.6g} m outside {key} [{_g(bounds[0])}, {_g(bounds[1])}]"
    bound = limits.max_position_error_m
    if bound is not None:
        error = math.dist([float(v) for v in reference_ned_m[:3]], [float(v) for v in position_ned_m[:3]])
        if not error <= bound:
            return f"position error {error:.6g} m above max_position_error_m {_g(bound)}"
    return None


class LimitWatch:
    """The limits against one reference: `check(t_s, eta)` is `crossed_limit` of eta's position
    and the reference at t_s. Callers pass the time as they pass it to the law (a link's stamp
    time_usec * 1e-6 on both ends), so that both ends decide on the same numbers."""

    def __init__(self, limits: Limits, trajectory) -> None:
        self.limits = limits
        self.trajectory = trajectory
        self._needs_reference = limits.max_position_error_m is not None

    def check(self, t_s: float, eta) -> str | None:
        reference = self.trajectory.eta(t_s) if self._needs_reference else eta
        return crossed_limit(eta, reference, self.limits)
