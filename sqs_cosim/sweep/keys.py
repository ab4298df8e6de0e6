"""The keys a sweep sets: 'table.key' in an experiment file, 'manipulator.N.key' in its N-th
[[manipulator]] table (from 1), and the plant: 'plant.fmu', 'plant.ssp' and 'plant.mapping'
(the FMU, the SSP system and the mapping that `run --fmu / --ssp --mapping` would take; they
are not experiment-file keys).

A key names a place; whether the value suits it is the experiment's own check
(`experiment_from_dict`), so a sweep accepts exactly what an experiment file accepts.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

from ..errors import ConfigError

EXPERIMENT_TABLES = ("experiment", "trajectory", "controller", "navigation", "link")
PLANT_KEYS = ("fmu", "ssp", "mapping")
# Keys whose values are files: relative paths in a sweep file are relative to the sweep file.
FILE_KEYS = ("experiment.vehicle", "controller.nominal_vehicle", "plant.fmu", "plant.ssp", "plant.mapping")


@dataclasses.dataclass(frozen=True)
class Key:
    text: str           # as written: 'controller.adaptation_gain', 'manipulator.1.value', 'plant.fmu'
    table: str          # experiment | trajectory | controller | manipulator | plant
    name: str
    index: int | None = None  # the manipulator's number (1-based)

    @property
    def is_plant(self) -> bool:
        return self.table == "plant"

    @property
    def is_file(self) -> bool:
        return self.text in FILE_KEYS


def parse_key(text: Any, where: str, base: dict) -> Key:
    """The key `text` of a sweep entry (`where` names it in messages), checked against the
    base experiment's TOML dict `base` for the manipulator count."""
    if not isinstance(text, str) or not text:
        raise ConfigError(f"{where}: 'key' must be a string such as 'controller.adaptation_gain'")
    parts = text.split(".")
    if parts[0] == "manipulator":
        if len(parts) != 3 or not parts[1].isdigit() or not parts[2]:
            raise ConfigError(f"{where}: key '{text}' must be 'manipulator.N.key', N counting the "
                              "[[manipulator]] tables from 1")
        number, count = int(parts[1]), len(base.get("manipulator", []))
        if not 1 <= number <= count:
            raise ConfigError(f"{where}: key '{text}': the base experiment has {count} [[manipulator]] "
                              f"table{'s' if count != 1 else ''}")
        return Key(text, "manipulator", parts[2], number)
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"{where}: key '{text}' must be 'table.key' (or 'manipulator.N.key')")
    table, name = parts
    if table == "plant":
        if name not in PLANT_KEYS:
            raise ConfigError(f"{where}: unknown key '{text}'; the plant's keys are plant.fmu, plant.ssp and "
                              "plant.mapping")
    elif table not in EXPERIMENT_TABLES:
        raise ConfigError(f"{where}: unknown table in key '{text}'; expected "
                          f"{', '.join(EXPERIMENT_TABLES)}, manipulator.N or plant")
    return Key(text, table, name)


def with_values(base: dict, settings: list[tuple[Key, Any]]) -> dict:
    """A deep copy of the experiment dict `base` with the experiment keys of `settings` set
    (plant keys are not the experiment file's and are left to the caller)."""
    data = copy.deepcopy(base)
    for key, value in settings:
        if key.is_plant:
            continue
        if key.table == "manipulator":
            data["manipulator"][key.index - 1][key.name] = copy.deepcopy(value)
        else:
            table = data.setdefault(key.table, {})
            if not isinstance(table, dict):
                raise ConfigError(f"[{key.table}] of the base experiment is not a table")
            table[key.name] = copy.deepcopy(value)
    return data
