"""A mapping held against an FMU's modelDescription: every mapped variable exists, with the
causality, type, variability and unit its role needs; every required role is mapped. Each
problem is one line naming the role and, where it helps, the FMU's candidate variables (close
names with the right causality)."""

from __future__ import annotations

import difflib
import math

from .plant_mapping import ACCELERATION_ROLES, START_ROLES, PlantMapping

_REAL = ("Real", "Float64")
_UNSPECIFIED_UNITS = ("", "1", "dimensionless", "-")
_ROLE_UNITS = {key: unit for key, _, unit in START_ROLES + ACCELERATION_ROLES} | {"thrust": "N"}


def _role_unit(role: str) -> str:
    """The unit of an output or start role ('outputs.position[1]' -> 'm')."""
    return _ROLE_UNITS[role.split(".", 1)[1].split("[", 1)[0]]


def _unit(variable) -> str:
    declared = getattr(variable, "declaredType", None)
    return variable.unit or (declared.unit if declared is not None else None) or ""


def _settable_at_start(variable) -> bool:
    """A parameter, or a variable whose start value the FMU takes (initial exact or approx)."""
    if variable.causality in ("parameter", "input"):
        return True
    return variable.causality in ("output", "local") and variable.initial in ("exact", "approx") \
        and variable.variability != "constant"


class _Checker:
    def __init__(self, md):
        self.md = md
        self.variables = {v.name: v for v in md.modelVariables}
        self.problems: list[str] = []
        self.stated_units: dict[str, str] = {}  # role -> what the mapping itself says of its unit

    def candidates(self, name: str, want) -> str:
        pool = [v.name for v in self.md.modelVariables if want(v)]
        close = difflib.get_close_matches(name, pool, n=4, cutoff=0.5) if name else []
        shown = close or pool[:6]
        if not shown:
            return ""
        more = "" if close or len(pool) <= 6 else f", ... ({len(pool)} in all)"
        return f"; candidates: {', '.join(shown)}{more}"

    def check(self, role: str, name: str, causality: str, unit: str | None) -> None:
        """One mapped variable: causality 'input', 'output' or 'start'."""
        wants = {
            "input": lambda v: v.causality == "input" and v.type in _REAL,
            "output": lambda v: v.causality in ("output", "local") and v.type in _REAL,
            "start": lambda v: _settable_at_start(v) and v.causality != "input" and v.type in _REAL,
        }[causality]
        variable = self.variables.get(name)
        if variable is None:
            self.problems.append(f"{role}: the FMU has no variable '{name}'{self.candidates(name, wants)}")
            return
        if causality == "input" and variable.causality != "input":
            self.problems.append(f"{role}: '{name}' is a {variable.causality}, not an input"
                                 f"{self.candidates(name, wants)}")
            return
        if causality == "output" and variable.causality not in ("output", "local"):
            self.problems.append(f"{role}: '{name}' is a {variable.causality}, not an output"
                                 f"{self.candidates(name, wants)}")
            return
        if causality == "start" and not _settable_at_start(variable):
            self.problems.append(f"{role}: '{name}' ({variable.causality}, initial {variable.initial}) cannot take "
                                 f"a start value; map a parameter{self.candidates(name, wants)}")
            return
        if variable.type not in _REAL:
            self.problems.append(f"{role}: '{name}' is {variable.type}, not a float64 (Real)")
            return
        if causality in ("input", "output") and variable.variability not in ("continuous", "discrete", None):
            self.problems.append(f"{role}: '{name}' has variability {variable.variability}; "
                                 "a signal must be continuous or discrete")
            return
        declared = _unit(variable)
        # A thruster input's "1" is a unit: a command; it is not the thrust in N the mapping says.
        unspecified = ("",) if role.startswith("inputs.thrusters") else _UNSPECIFIED_UNITS
        if unit is not None and declared not in unspecified and declared != unit:
            wanted = self.stated_units.get(role, f"the role needs {unit}")
            hint = (f" (if it is in {unit} all the same, say so: inputs.thrusters.unit = \"{declared}\")"
                    if role.startswith("inputs.thrusters") and role not in self.stated_units else "")
            self.problems.append(f"{role}: the FMU declares '{name}' in {declared}, {wanted}{hint}")

    def parameter(self, name: str, value) -> None:
        variable = self.variables.get(name)
        want = lambda v: v.causality == "parameter"  # noqa: E731
        if variable is None:
            self.problems.append(f"parameters: the FMU has no variable '{name}'{self.candidates(name, want)}")
        elif not _settable_at_start(variable):
            self.problems.append(f"parameters: '{name}' is a {variable.causality} and cannot be set")
        elif isinstance(value, bool) != (variable.type == "Boolean"):
            self.problems.append(f"parameters: '{name}' is {variable.type}, given {type(value).__name__} {value!r}")
        else:
            bounds = _declared_bounds(variable)
            if bounds is not None and not isinstance(value, bool) and not bounds[0] <= value <= bounds[1]:
                self.problems.append(f"parameters: '{name}' = {value!r} is outside the FMU's declared range "
                                     f"{bounds[0]:g} .. {bounds[1]:g}")


def _declared_bounds(variable) -> tuple[float, float] | None:
    """The min and max the modelDescription declares for a variable (or its type), None if neither."""
    declared = getattr(variable, "declaredType", None)
    low = variable.min if variable.min is not None else getattr(declared, "min", None)
    high = variable.max if variable.max is not None else getattr(declared, "max", None)
    if low is None and high is None:
        return None
    try:
        return (float(low) if low is not None else -math.inf, float(high) if high is not None else math.inf)
    except (TypeError, ValueError):
        return None  # a malformed bound is the validator's to report


def check_mapping(md, mapping: PlantMapping) -> list[str]:
    """Every problem of `mapping` against the FMU described by `md`, one line each."""
    checker = _Checker(md)
    for role in mapping.missing_roles():
        kind = "input" if role.startswith("inputs") else "output" if role.startswith("outputs") else "start"
        want = {"input": lambda v: v.causality == "input",
                "output": lambda v: v.causality == "output",
                "start": lambda v: _settable_at_start(v) and v.causality != "input"}[kind]
        pool = [v.name for v in md.modelVariables if want(v)]
        shown = ", ".join(pool[:8]) + (f", ... ({len(pool)} in all)" if len(pool) > 8 else "")
        checker.problems.append(f"unmapped required role '{role}'" + (f"; the FMU's candidates: {shown}" if pool else ""))
    for role, name in _input_roles(mapping):
        unit = mapping.thrusters.expected_unit if role.startswith("inputs.thrusters") else "m/s"
        if role.startswith("inputs.thrusters") and mapping.thrusters.unit is not None:
            checker.stated_units[role] = f"the mapping says {unit} (inputs.thrusters.unit)"
        checker.check(role, name, "input", unit)
    for role, name in _output_roles(mapping):
        checker.check(role, name, "output", _role_unit(role))
    for role, name in _start_roles(mapping):
        checker.check(role, name, "start", _role_unit(role))
    for name, value in mapping.parameters.items():
        checker.parameter(name, value)
    checker.problems += _roles_shared(mapping)
    return checker.problems


def _roles_shared(mapping: PlantMapping) -> list[str]:
    """One variable in one role: an input fed by two commands (thruster_cmd_1 for every
    thruster) or an output read for two state components ([x, x, x]) runs to completion with a
    wrong result, so it is refused. The same variable may be an output and a start value."""
    problems = []
    for what, roles in (("input", _input_roles(mapping)), ("output", _output_roles(mapping)),
                        ("start value", _start_roles(mapping))):
        first: dict[str, str] = {}
        for role, name in roles:
            if name in first:
                problems.append(f"{role}: '{name}' already serves {first[name]}; an FMU {what} serves one role")
            else:
                first[name] = role
    return problems


def _input_roles(mapping: PlantMapping):
    if mapping.thrusters is not None:
        yield from ((f"inputs.thrusters (thruster {k})", name)
                    for k, name in zip(mapping.thrusters.slots, mapping.thrusters.variables))
    if mapping.current is not None:
        yield from ((f"inputs.current[{axis}]", name) for axis, name in zip("123", mapping.current))


def _output_roles(mapping: PlantMapping):
    for role, names in mapping.outputs.items():
        yield from ((f"outputs.{role}[{i}]", name) for i, name in enumerate(names, start=1))
    if mapping.thrust_outputs is not None:
        yield from ((f"outputs.thrust[{i}]", name) for i, name in enumerate(mapping.thrust_outputs, start=1))


def _start_roles(mapping: PlantMapping):
    for role, names in mapping.start.items():
        yield from ((f"start.{role}" if role == "heading" else f"start.{role}[{i}]", name)
                    for i, name in enumerate(names, start=1))
