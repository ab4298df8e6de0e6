"""A mapping held against an FMU's modelDescription: every mapped variable exists, with the
causality, type, variability and unit its role needs; every required role is mapped. Each
problem is one line naming the role and, where it helps, the FMU's candidate variables (close
names with the right causality)."""

from __future__ import annotations

import difflib

from .plant_mapping import START_ROLES, PlantMapping

_REAL = ("Real", "Float64")
_UNSPECIFIED_UNITS = ("", "1", "dimensionless", "-")
_ROLE_UNITS = {key: unit for key, _, unit in START_ROLES}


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
        if unit is not None and declared not in _UNSPECIFIED_UNITS and declared != unit:
            self.problems.append(f"{role}: '{name}' is in {declared}, the role needs {unit}")

    def parameter(self, name: str, value) -> None:
        variable = self.variables.get(name)
        want = lambda v: v.causality == "parameter"  # noqa: E731
        if variable is None:
            self.problems.append(f"parameters: the FMU has no variable '{name}'{self.candidates(name, want)}")
        elif not _settable_at_start(variable):
            self.problems.append(f"parameters: '{name}' is a {variable.causality} and cannot be set")
        elif isinstance(value, bool) != (variable.type == "Boolean"):
            self.problems.append(f"parameters: '{name}' is {variable.type}, given {type(value).__name__} {value!r}")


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
    if mapping.thrusters is not None:
        unit = mapping.thrusters.expected_unit
        for k, name in zip(mapping.thrusters.slots, mapping.thrusters.variables):
            checker.check(f"inputs.thrusters (thruster {k})", name, "input", unit)
    if mapping.current is not None:
        for axis, name in zip("123", mapping.current):
            checker.check(f"inputs.current[{axis}]", name, "input", "m/s")
    for role, names in mapping.outputs.items():
        for i, name in enumerate(names):
            checker.check(f"outputs.{role}[{i}]", name, "output", _ROLE_UNITS[role])
    if mapping.thrust_outputs is not None:
        for i, name in enumerate(mapping.thrust_outputs):
            checker.check(f"outputs.thrust[{i}]", name, "output", "N")
    for role, names in mapping.start.items():
        for i, name in enumerate(names):
            checker.check(f"start.{role}" if role == "heading" else f"start.{role}[{i}]", name, "start",
                          _ROLE_UNITS[role])
    for name, value in mapping.parameters.items():
        checker.parameter(name, value)
    return checker.problems
