"""A mapping held against an FMU's modelDescription: every mapped variable exists, with the
causality, type, variability and unit its role needs; every required role is mapped. Each
problem is one line naming the role and, where it helps, the FMU's candidate variables (close
names with the right causality)."""

from __future__ import annotations

import difflib
import math

from .causality import settable_at_start
from .plant_mapping import PlantMapping
from .template import component_candidates
from .variable_units import mapped_variables, unit_plan, unitless_warning

_REAL = ("Real", "Float64")
_CAUSALITY = {"inputs": "input", "outputs": "output", "start": "start"}  # of a role, by its table


class _Checker:
    def __init__(self, md, mapping: PlantMapping):
        self.md = md
        self.mapping = mapping
        self.variables = {v.name: v for v in md.modelVariables}
        self.problems: list[str] = []

    def candidates(self, name: str, want, mapped=None) -> str:
        """'; candidates: ...': the variables that fit the role by causality, unit and the
        words of their names (`template.component_candidates`), else similar names."""
        if mapped is not None:
            m = self.mapping
            fit = [n for n in component_candidates(self.md, mapped.key, mapped.index, m.world_frame, m.body_frame,
                                                   m.linear_velocity_frame, m.angular_velocity_frame) if n != name]
            pool = [v.name for v in self.md.modelVariables if want(v)]
            close = difflib.get_close_matches(name, pool, n=4, cutoff=0.5) if name else []
            shown = (fit + [n for n in close if n not in fit])[:4]
            return f"; candidates: {', '.join(shown)}" if shown else ""
        pool = [v.name for v in self.md.modelVariables if want(v)]
        close = difflib.get_close_matches(name, pool, n=4, cutoff=0.5) if name else []
        shown = close or pool[:6]
        if not shown:
            return ""
        more = "" if close or len(pool) <= 6 else f", ... ({len(pool)} in all)"
        return f"; candidates: {', '.join(shown)}{more}"

    def check(self, role: str, name: str, causality: str, mapped=None) -> bool:
        """One mapped variable: causality 'input', 'output' or 'start'; False after a problem."""
        wants = {
            "input": lambda v: v.causality == "input" and v.type in _REAL,
            "output": lambda v: v.causality in ("output", "local") and v.type in _REAL,
            "start": lambda v: settable_at_start(v) and v.causality != "input" and v.type in _REAL,
        }[causality]
        variable = self.variables.get(name)
        problem = None
        if variable is None:
            problem = f"the FMU has no variable '{name}'{self.candidates(name, wants, mapped)}"
        elif causality == "input" and variable.causality != "input":
            problem = f"'{name}' is a {variable.causality}, not an input{self.candidates(name, wants, mapped)}"
        elif causality == "output" and variable.causality not in ("output", "local"):
            problem = f"'{name}' is a {variable.causality}, not an output{self.candidates(name, wants, mapped)}"
        elif causality == "start" and not settable_at_start(variable):
            problem = (f"'{name}' ({variable.causality}, initial {variable.initial}) cannot take "
                       f"a start value; map a parameter{self.candidates(name, wants, mapped)}")
        elif getattr(variable, "dimensions", None):
            problem = (f"'{name}' is a {variable.type} array of dimensions {_dimensions(variable)}; a role takes "
                       "a scalar float64 (Real), one variable per value")
        elif variable.type not in _REAL:
            problem = f"'{name}' is {variable.type}, not a float64 (Real)"
        elif causality in ("input", "output") and variable.variability not in ("continuous", "discrete", None):
            problem = f"'{name}' has variability {variable.variability}; a signal must be continuous or discrete"
        if problem is not None:
            self.problems.append(f"{role}: {problem}")
        return problem is None

    def parameter(self, name: str, value) -> None:
        variable = self.variables.get(name)
        want = lambda v: v.causality == "parameter"  # noqa: E731
        if variable is None:
            self.problems.append(f"parameters: the FMU has no variable '{name}'{self.candidates(name, want)}")
        elif not settable_at_start(variable):
            self.problems.append(f"parameters: '{name}' is a {variable.causality} and cannot be set")
        elif isinstance(value, bool) != (variable.type == "Boolean"):
            self.problems.append(f"parameters: '{name}' is {variable.type}, given {type(value).__name__} {value!r}")
        else:
            bounds = _declared_bounds(variable)
            if bounds is not None and not isinstance(value, bool) and not bounds[0] <= value <= bounds[1]:
                self.problems.append(f"parameters: '{name}' = {value!r} is outside the FMU's declared range "
                                     f"{bounds[0]:g} .. {bounds[1]:g}")


def _dimensions(variable) -> str:
    """[3, 4]: each dimension's size, or the value reference of the variable that sets it."""
    sizes = [d.start if getattr(d, "start", None) is not None else f"vr {d.valueReference}"
             for d in variable.dimensions]
    return "[" + ", ".join(str(size) for size in sizes) + "]"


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
    checker = _Checker(md, mapping)
    for role in mapping.missing_roles():
        kind = "input" if role.startswith("inputs") else "output" if role.startswith("outputs") else "start"
        want = {"input": lambda v: v.causality == "input",
                "output": lambda v: v.causality == "output",
                "start": lambda v: settable_at_start(v) and v.causality != "input"}[kind]
        pool = [v.name for v in md.modelVariables if want(v)]
        shown = ", ".join(pool[:8]) + (f", ... ({len(pool)} in all)" if len(pool) > 8 else "")
        checker.problems.append(f"unmapped required role '{role}'" + (f"; the FMU's candidates: {shown}" if pool else ""))
    units = unit_plan(md, mapping)
    for v in mapped_variables(mapping):
        if checker.check(v.label, v.name, _CAUSALITY[v.key.split(".")[0]], v) and v.label in units.problems:
            checker.problems.append(units.problems[v.label])
    for name, value in mapping.parameters.items():
        checker.parameter(name, value)
    checker.problems += _roles_shared(mapping)
    return checker.problems


def foreign_to_builtin(md, mapping: PlantMapping, fmu_path) -> str | None:
    """For an FMU held to the built-in mapping (no --mapping) that has none of our plant's
    variables: the one problem to report, with the command that writes its mapping, in place
    of one line per role (47 of them)."""
    if not mapping.builtin:
        return None
    names = {v.name for v in md.modelVariables}
    if any(v.name in names for v in mapped_variables(mapping)):
        return None
    return (f"{fmu_path.name} has none of our plant's variables (thruster_cmd_1, x, phi, u, ...), so it needs a "
            f"mapping file; write one from its variables: sqs-cosim fmu mapping {fmu_path} --out "
            f"{fmu_path.stem}.toml, edit it, then check it with --mapping {fmu_path.stem}.toml")


def mapping_warnings(md, mapping: PlantMapping) -> list[str]:
    """What a run goes ahead with but a user should look at: mapped variables of roles with
    units that neither the FMU nor the mapping gives a unit."""
    warning = unitless_warning(unit_plan(md, mapping).unitless)
    return [warning] if warning else []


def _roles_shared(mapping: PlantMapping) -> list[str]:
    """One variable in one role: an input fed by two commands (thruster_cmd_1 for every
    thruster) or an output read for two state components ([x, x, x]) runs to completion with a
    wrong result, so it is refused. The same variable may be an output and a start value."""
    problems = []
    for table, what in (("inputs", "input"), ("outputs", "output"), ("start", "start value")):
        first: dict[str, str] = {}
        for v in mapped_variables(mapping):
            if v.key.split(".")[0] != table:
                continue
            if v.name in first:
                problems.append(f"{v.label}: '{v.name}' already serves {first[v.name]}; an FMU {what} serves one role")
            else:
                first[v.name] = v.label
    return problems
