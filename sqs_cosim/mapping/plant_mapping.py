"""Plant mapping files: how a third-party FMU's own variables play the roles of the
canonical plant interface (thruster inputs, an optional current input, NED position, attitude,
body velocities; start values that carry the experiment's initial state, each role optional;
parameter overrides). The same file maps an SSP system's connectors (`--ssp`).

A mapping is TOML (docs/swapping-fmus.md has a full example). `load_mapping` reads and checks its
structure (unknown keys, wrong types: ConfigError naming the key); `check_mapping` (in
`mapping_check`) holds it against an FMU's modelDescription. Our own plant FMU has the
built-in identity mapping, `builtin_mapping()`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

from ..cosim.ssp_system import SCHEMES as SSP_SCHEMES
from ..errors import ConfigError
from ..fmu.me_slave import DEFAULT_STEP_S as ME_DEFAULT_STEP_S
from ..fmu.me_slave import MIN_STEP_S as ME_MIN_STEP_S
from ..fmu.ssd import CARRIED_MAPPING, carried_mapping_text
from ..tomlfile import read_toml
from ..vehicle.kinematics import STATE_NAMES
from ..vehicle.params import N_THRUSTER_SLOTS
from .conventions import BODY_FRAMES, WORLD_FRAMES

# What a thruster input of the FMU means, and the unit it has when scale = 1, offset = 0.
THRUSTER_QUANTITIES = {"command": "1", "thrust_n": "N", "propeller_speed_rad_s": "rad/s"}
LINEAR_VELOCITY_FRAMES = ("body", "world")
ANGULAR_VELOCITY_FRAMES = ("body", "world", "euler_rates")

# The roles of the state, in [outputs] and [start]: (key, length, unit).
STATE_ROLES = (("position", 3, "m"), ("euler", 3, "rad"), ("quaternion", 4, "1"),
               ("linear_velocity", 3, "m/s"), ("angular_velocity", 3, "rad/s"))
# [outputs] may also map what an accelerometer needs (ArduPilot SITL's JSON link, bridge/sitl), both
# optional, in the FMU's body frame: the body origin's acceleration and the specific force
# (acceleration minus gravity). Unmapped, that link differences the velocity instead.
ACCELERATION_ROLES = (("acceleration", 3, "m/s2"), ("specific_force", 3, "m/s2"))
# [outputs] commands: a plant whose controller is inside it (the closed loop of `sqs-cosim export
# system`) names that controller's eight thruster commands, in [-1, 1], and maps no [inputs.thrusters]:
# the run has no controller of ours, and records these (`tracking_run.InSystemMode`).
COMMANDS_ROLE = ("commands", N_THRUSTER_SLOTS, "1")
# [start] has one more: the heading alone (yaw in the FMU's world frame), one variable.
HEADING_ROLE = ("heading", 1, "rad")
CURRENT_UNIT = "m/s"  # inputs.current, in world_frame axes
THRUST_UNIT = "N"  # outputs.thrust
START_ROLES = STATE_ROLES + (HEADING_ROLE,)
DEFAULT_START_TOLERANCE = 1e-6  # per state component, in m, rad, m/s, rad/s
LATE_OUTPUT_POLICIES = ("start_values", "refuse")
_TABLES = ("plant", "inputs", "outputs", "start", "parameters")
_PLANT_KEYS = ("name", "world_frame", "body_frame", "model_exchange_step_s", "ssp_scheme")
_SCALING_KEYS = ("unit", "scale", "offset")
_THRUSTER_KEYS = ("variables", "slots", "quantity") + _SCALING_KEYS
_ROLE_KEYS = ("variables",) + _SCALING_KEYS  # a role written as a table: [outputs.euler] variables, unit, ...
_OUTPUT_KEYS = (tuple(r[0] for r in STATE_ROLES + ACCELERATION_ROLES + (COMMANDS_ROLE,))
                + ("linear_velocity_frame", "angular_velocity_frame", "thrust"))
_START_OPTION_KEYS = ("accept_plant_initial_state", "tolerance", "late_outputs")
_START_KEYS = tuple(r[0] for r in START_ROLES) + _START_OPTION_KEYS


@dataclasses.dataclass(frozen=True)
class Scaling:
    """What a mapping states of one role's variables: the unit the FMU's values are in (one
    for all, or one each; None: what the FMU declares, else the role's own unit), and then
    FMU value = scale * (value in that unit) + offset, one number or one each (a sign: -1).
    `variable_units` resolves it against the FMU."""

    unit: str | tuple[str | None, ...] | None = None
    scale: float | tuple[float, ...] = 1.0
    offset: float | tuple[float, ...] = 0.0

    def unit_of(self, index: int) -> str | None:
        return self.unit[index] if isinstance(self.unit, tuple) else self.unit

    def scale_of(self, index: int) -> float:
        return self.scale[index] if isinstance(self.scale, tuple) else self.scale

    def offset_of(self, index: int) -> float:
        return self.offset[index] if isinstance(self.offset, tuple) else self.offset


@dataclasses.dataclass(frozen=True)
class ThrusterInputs:
    """FMU value = scale * q(command) + offset, q the `quantity` of the clipped command in the
    FMU's unit (`unit`, or what the FMU declares; converted from the quantity's); scale and
    offset one number for every thruster, or one each (a thruster mounted reversed: -1)."""

    variables: tuple[str, ...]
    slots: tuple[int, ...]  # the canonical thruster (1..8) each variable serves
    quantity: str = "command"
    scale: float | tuple[float, ...] = 1.0
    offset: float | tuple[float, ...] = 0.0
    unit: str | tuple[str | None, ...] | None = None  # the unit the FMU receives; None: as it declares

    @property
    def scaling(self) -> Scaling:
        return Scaling(self.unit, self.scale, self.offset)

    @property
    def quantity_unit(self) -> str:
        return THRUSTER_QUANTITIES[self.quantity]


@dataclasses.dataclass(frozen=True)
class StartPolicy:
    """How the master holds the plant's state after initialization to the experiment's
    initial state ([start] of the mapping; `mapping_start` applies it)."""

    accept_plant_initial_state: bool = False  # True: warn and start from the plant's state
    tolerance: float = DEFAULT_START_TOLERANCE  # per component, m, rad, m/s, rad/s
    late_outputs: str = "start_values"  # outputs that miss the written start values: use those, or refuse


@dataclasses.dataclass(frozen=True)
class PlantMapping:
    name: str
    origin: str
    world_frame: str = "NED"
    body_frame: str = "FRD"
    thrusters: ThrusterInputs | None = None
    current: tuple[str, ...] | None = None  # world frame of the FMU, m/s
    outputs: dict[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)  # STATE_ROLES keys
    linear_velocity_frame: str = "body"
    angular_velocity_frame: str = "body"
    thrust_outputs: tuple[str, ...] | None = None  # N, one per thruster variable
    start: dict[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)  # START_ROLES keys, all optional
    start_policy: StartPolicy = StartPolicy()
    # What the file states of the other roles' units, scale and offset, by role
    # ("outputs.euler", "start.heading", "inputs.current", "outputs.thrust"); a role absent: nothing.
    scaling: dict[str, Scaling] = dataclasses.field(default_factory=dict)
    parameters: dict[str, float | int | bool] = dataclasses.field(default_factory=dict)
    model_exchange_step_s: float = ME_DEFAULT_STEP_S
    ssp_scheme: str = "gauss-seidel"  # an SSP system's co-simulation scheme (`--ssp` only)
    builtin: bool = False

    def missing_roles(self) -> list[str]:
        """Required roles the file does not map (each a problem for `fmu check`). Every
        [start] role is optional: what is not mapped starts where the FMU starts."""
        missing = []
        if self.thrusters is None and not self.holds_controller:
            missing.append("inputs.thrusters")
        for role in ("position", "linear_velocity", "angular_velocity"):
            if role not in self.outputs:
                missing.append(f"outputs.{role}")
        if "euler" not in self.outputs and "quaternion" not in self.outputs:
            missing.append("outputs.euler or outputs.quaternion")
        return missing

    @property
    def holds_controller(self) -> bool:
        """The plant holds its own controller: the mapping reads its commands ([outputs] commands)."""
        return COMMANDS_ROLE[0] in self.outputs

    def unmapped_start_roles(self) -> list[str]:
        """The [start] roles the file leaves to the FMU (position, attitude, velocities)."""
        unmapped = [f"start.{role}" for role in ("position",) if role not in self.start]
        attitude = [r for r in ("euler", "quaternion") if r in self.start]
        if not attitude:
            unmapped.append("start.euler" if "heading" not in self.start else "start.euler (roll, pitch)")
        unmapped += [f"start.{role}" for role in ("linear_velocity", "angular_velocity") if role not in self.start]
        return unmapped

    def require_complete(self) -> None:
        missing = self.missing_roles()
        if missing:
            raise ConfigError(f"{self.origin}: the mapping does not map the required role "
                              f"'{missing[0]}'" + (f" ({len(missing) - 1} more)" if len(missing) > 1 else ""))


def builtin_mapping() -> PlantMapping:
    """Our plant FMU: every role under its canonical name (the identity mapping)."""
    return PlantMapping(
        name="sqs-cosim plant (built in)",
        origin="built-in mapping",
        thrusters=ThrusterInputs(tuple(f"thruster_cmd_{k}" for k in range(1, 9)), tuple(range(1, 9))),
        current=("current_n", "current_e", "current_d"),
        outputs={"position": ("x", "y", "z"), "euler": ("phi", "theta", "psi"),
                 "quaternion": ("q_w", "q_x", "q_y", "q_z"),
                 "linear_velocity": ("u", "v", "w"), "angular_velocity": ("p", "q", "r")},
        thrust_outputs=tuple(f"thrust_{k}" for k in range(1, 9)),
        start={"position": tuple(f"{n}0" for n in STATE_NAMES[0:3]),
               "euler": tuple(f"{n}0" for n in STATE_NAMES[3:6]),
               "linear_velocity": tuple(f"{n}0" for n in STATE_NAMES[6:9]),
               "angular_velocity": tuple(f"{n}0" for n in STATE_NAMES[9:12])},
        builtin=True,
    )


# -- reading ---------------------------------------------------------------------------------

def _unknown(table: dict, allowed: tuple[str, ...], where: str, origin: str) -> None:
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{origin}: unknown key '{where}{key}'; expected one of {', '.join(allowed)}")


def _names(value: Any, key: str, origin: str, length: int | None = None) -> tuple[str, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise ConfigError(f"{origin}: '{key}' must be a list of FMU variable names")
    if length is not None and len(value) != length:
        raise ConfigError(f"{origin}: '{key}' must name {length} variables, got {len(value)}")
    return tuple(value)


def _number(value: Any, key: str, origin: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{origin}: '{key}' must be a finite number, got {value!r}")
    return float(value)


def _per_variable(value: Any, count: int, key: str, origin: str, what: str) -> float | tuple[float, ...]:
    """One finite number, or a list of one per (thruster) variable."""
    if not isinstance(value, list):
        return _number(value, key, origin)
    if len(value) != count:
        raise ConfigError(f"{origin}: '{key}' must be one number or {count} (one per {what}), "
                          f"got {len(value)}")
    return tuple(_number(v, f"{key}[{k}]", origin) for k, v in enumerate(value, start=1))


def _units(value: Any, count: int, key: str, origin: str) -> str | tuple[str, ...]:
    """One unit name, or a list of one per variable."""
    if isinstance(value, str) and value.strip():
        return value.strip()
    if isinstance(value, list) and len(value) == count and all(isinstance(v, str) and v.strip() for v in value):
        return tuple(v.strip() for v in value)
    raise ConfigError(f"{origin}: '{key}' must be a unit (a string such as \"deg\") or a list of {count}, "
                      f"one per variable, got {value!r}")


def _scaling(table: dict, count: int, key: str, origin: str, what: str = "variable") -> Scaling:
    """unit, scale and offset of a role table (each optional)."""
    return Scaling(
        unit=_units(table["unit"], count, f"{key}.unit", origin) if "unit" in table else None,
        scale=_per_variable(table.get("scale", 1.0), count, f"{key}.scale", origin, what),
        offset=_per_variable(table.get("offset", 0.0), count, f"{key}.offset", origin, what),
    )


def _role(value: Any, key: str, origin: str, length: int | None, scaling: dict[str, Scaling]) -> tuple[str, ...]:
    """A role's variables: a list of names, or a table with `variables` and optionally `unit`,
    `scale`, `offset` (kept in `scaling` under `key`)."""
    if not isinstance(value, dict):
        return _names(value, key, origin, length)
    _unknown(value, _ROLE_KEYS, f"{key}.", origin)
    if "variables" not in value:
        raise ConfigError(f"{origin}: missing key '{key}.variables'")
    names = _names(value["variables"], f"{key}.variables", origin, length)
    found = _scaling(value, len(names), key, origin)
    if found != Scaling():
        scaling[key] = found
    return names


def _choice(value: Any, choices: tuple[str, ...], key: str, origin: str) -> str:
    if value not in choices:
        raise ConfigError(f"{origin}: '{key}' must be one of {', '.join(choices)}, got {value!r}")
    return value


def _thrusters(table: Any, origin: str) -> ThrusterInputs:
    if not isinstance(table, dict):
        raise ConfigError(f"{origin}: 'inputs.thrusters' must be a table")
    _unknown(table, _THRUSTER_KEYS, "inputs.thrusters.", origin)
    if "variables" not in table:
        raise ConfigError(f"{origin}: missing key 'inputs.thrusters.variables'")
    names = _names(table["variables"], "inputs.thrusters.variables", origin)
    if len(names) > N_THRUSTER_SLOTS:
        raise ConfigError(f"{origin}: 'inputs.thrusters.variables' names {len(names)} thrusters; "
                          f"the master has {N_THRUSTER_SLOTS} slots")
    slots = table.get("slots", list(range(1, len(names) + 1)))
    if (not isinstance(slots, list) or len(slots) != len(names) or len(set(slots)) != len(slots)
            or not all(isinstance(s, int) and not isinstance(s, bool) and 1 <= s <= N_THRUSTER_SLOTS for s in slots)):
        raise ConfigError(f"{origin}: 'inputs.thrusters.slots' must give a distinct thruster number "
                          f"1..{N_THRUSTER_SLOTS} for each of the {len(names)} variables")
    scaling = _scaling(table, len(names), "inputs.thrusters", origin, "thruster variable")
    return ThrusterInputs(
        variables=names, slots=tuple(slots),
        quantity=_choice(table.get("quantity", "command"), tuple(THRUSTER_QUANTITIES), "inputs.thrusters.quantity", origin),
        scale=scaling.scale, offset=scaling.offset, unit=scaling.unit,
    )


def _state_roles(table: Any, allowed: tuple[str, ...], prefix: str, origin: str,
                 scaling: dict[str, Scaling]) -> dict[str, tuple[str, ...]]:
    if not isinstance(table, dict):
        raise ConfigError(f"{origin}: '[{prefix.rstrip('.')}]' must be a table")
    _unknown(table, allowed, prefix, origin)
    lengths = {key: length for key, length, _ in STATE_ROLES + ACCELERATION_ROLES + (COMMANDS_ROLE,)}  # `allowed` has refused the rest
    return {key: _role(table[key], prefix + key, origin, lengths[key], scaling) for key in lengths if key in table}


def _start(table: Any, origin: str, scaling: dict[str, Scaling]) -> tuple[dict[str, tuple[str, ...]], StartPolicy]:
    """[start]: the state roles, `heading = "VAR"` (or a table with `variables = ["VAR"]`), and
    the policy keys."""
    roles = _state_roles(table, _START_KEYS, "start.", origin, scaling)
    if "heading" in table:
        heading = table["heading"]
        if isinstance(heading, dict):
            heading = _role(heading, "start.heading", origin, 1, scaling)[0]
        if not isinstance(heading, str) or not heading:
            raise ConfigError(f"{origin}: 'start.heading' must be one FMU variable name (a string), "
                              f"got {heading!r}")
        clash = [r for r in ("euler", "quaternion") if r in roles]
        if clash:
            raise ConfigError(f"{origin}: 'start.heading' and 'start.{clash[0]}' both set the yaw; "
                              "map one of them")
        roles["heading"] = (heading,)
    accept = table.get("accept_plant_initial_state", False)
    if not isinstance(accept, bool):
        raise ConfigError(f"{origin}: 'start.accept_plant_initial_state' must be true or false, got {accept!r}")
    tolerance = _number(table.get("tolerance", DEFAULT_START_TOLERANCE), "start.tolerance", origin)
    if tolerance <= 0:
        raise ConfigError(f"{origin}: 'start.tolerance' must be positive, got {tolerance}")
    late = _choice(table.get("late_outputs", "start_values"), LATE_OUTPUT_POLICIES, "start.late_outputs", origin)
    return roles, StartPolicy(accept_plant_initial_state=accept, tolerance=tolerance, late_outputs=late)


def mapping_from_dict(data: dict, origin: str) -> PlantMapping:
    _unknown(data, _TABLES, "", origin)
    plant = data.get("plant", {})
    _unknown(plant, _PLANT_KEYS, "plant.", origin)
    world = _choice(plant.get("world_frame", "NED"), WORLD_FRAMES, "plant.world_frame", origin)
    body = _choice(plant.get("body_frame", "FRD"), BODY_FRAMES, "plant.body_frame", origin)
    me_step = _number(plant.get("model_exchange_step_s", ME_DEFAULT_STEP_S), "plant.model_exchange_step_s", origin)
    if not me_step >= ME_MIN_STEP_S:
        raise ConfigError(f"{origin}: 'plant.model_exchange_step_s' must be at least {ME_MIN_STEP_S:g} s, got {me_step}")

    inputs = data.get("inputs", {})
    _unknown(inputs, ("thrusters", "current"), "inputs.", origin)
    thrusters = _thrusters(inputs["thrusters"], origin) if "thrusters" in inputs else None
    current = None
    scaling: dict[str, Scaling] = {}
    if "current" in inputs:
        table = inputs["current"]
        if not isinstance(table, dict):
            raise ConfigError(f"{origin}: 'inputs.current' must be a table")
        current = _role(table, "inputs.current", origin, 3, scaling)

    outputs_table = data.get("outputs", {})
    outputs = _state_roles(outputs_table, _OUTPUT_KEYS, "outputs.", origin, scaling)
    if COMMANDS_ROLE[0] in outputs and thrusters is not None:
        raise ConfigError(f"{origin}: 'outputs.commands' reads the commands of the plant's own controller, and "
                          "'inputs.thrusters' would drive its thrusters with ours; map one of them")
    thrust = None
    if "thrust" in outputs_table:
        count = len(thrusters.variables) if thrusters else COMMANDS_ROLE[1] if COMMANDS_ROLE[0] in outputs else None
        thrust = _role(outputs_table["thrust"], "outputs.thrust", origin, count, scaling)
    start, policy = _start(data.get("start", {}), origin, scaling)
    parameters = data.get("parameters", {})
    if not isinstance(parameters, dict):
        raise ConfigError(f"{origin}: '[parameters]' must be a table of FMU variable = value")
    for key, value in parameters.items():
        if not isinstance(value, (bool, int, float)) or (isinstance(value, float) and not math.isfinite(value)):
            raise ConfigError(f"{origin}: 'parameters.{key}' must be a finite number or a boolean, got {value!r}")
    return PlantMapping(
        name=str(plant.get("name", Path(origin).stem)),
        origin=origin,
        world_frame=world,
        body_frame=body,
        thrusters=thrusters,
        current=current,
        outputs=outputs,
        linear_velocity_frame=_choice(outputs_table.get("linear_velocity_frame", "body"), LINEAR_VELOCITY_FRAMES,
                                      "outputs.linear_velocity_frame", origin),
        angular_velocity_frame=_choice(outputs_table.get("angular_velocity_frame", "body"), ANGULAR_VELOCITY_FRAMES,
                                       "outputs.angular_velocity_frame", origin),
        thrust_outputs=thrust,
        start=start,
        start_policy=policy,
        scaling=scaling,
        parameters=dict(parameters),
        model_exchange_step_s=me_step,
        ssp_scheme=_choice(plant.get("ssp_scheme", SSP_SCHEMES[0]), SSP_SCHEMES, "plant.ssp_scheme", origin),
    )


def carried_mapping(ssp_path: str | Path) -> PlantMapping | None:
    """The mapping an .ssp carries (`sqs-cosim export system` writes one: `fmu.ssd.CARRIED_MAPPING`),
    used when no --mapping is given; None when it carries none."""
    text = carried_mapping_text(ssp_path)
    if text is None:
        return None
    origin = f"{Path(ssp_path).name} ({CARRIED_MAPPING})"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{origin} is not valid TOML: {exc}") from None
    return mapping_from_dict(data, origin=origin)


def load_mapping(path: str | Path) -> PlantMapping:
    file = Path(path)
    data = read_toml(file, "mapping file")
    return mapping_from_dict(data, origin=str(file))
