"""Integer time: the plant's communication step and the controller period in microseconds,
the controller running every `decimation` plant steps. Time is k * step, never t += dt."""

from __future__ import annotations

import dataclasses

from ..errors import ConfigError

US_PER_S = 1_000_000


def seconds_to_us(value_s: float, name: str) -> int:
    """Whole microseconds of a duration given in seconds; refuse what is not a whole number."""
    us = round(value_s * US_PER_S)
    if us <= 0 or abs(us - value_s * US_PER_S) > 1e-6 * max(1.0, abs(value_s * US_PER_S)):
        raise ConfigError(f"'{name}' = {value_s} s must be a positive whole number of microseconds")
    return us


@dataclasses.dataclass(frozen=True)
class Timebase:
    plant_step_us: int
    controller_period_us: int

    def __post_init__(self) -> None:
        if self.plant_step_us <= 0 or self.controller_period_us <= 0:
            raise ConfigError("plant step and controller period must be positive")
        if self.controller_period_us % self.plant_step_us:
            raise ConfigError(
                f"controller period {self.controller_period_us} us is not a whole multiple of the "
                f"plant step {self.plant_step_us} us; choose a period that the step divides"
            )

    @classmethod
    def from_seconds(cls, plant_step_s: float, controller_period_s: float) -> "Timebase":
        return cls(seconds_to_us(plant_step_s, "plant_step_s"), seconds_to_us(controller_period_s, "controller_period_s"))

    @property
    def decimation(self) -> int:
        """Plant steps per controller period."""
        return self.controller_period_us // self.plant_step_us

    @property
    def plant_step_s(self) -> float:
        return self.plant_step_us / US_PER_S

    @property
    def controller_period_s(self) -> float:
        return self.controller_period_us / US_PER_S

    def time_s(self, step: int) -> float:
        return step * self.plant_step_us / US_PER_S

    def steps_for(self, duration_s: float) -> int:
        """Plant steps covering `duration_s`, rounded to whole controller periods."""
        periods = round(duration_s * US_PER_S / self.controller_period_us)
        if periods <= 0:
            raise ConfigError(f"duration {duration_s} s is shorter than one controller period")
        return periods * self.decimation
