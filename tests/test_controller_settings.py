"""Each controller setting is defined, defaulted and checked once: in `ControllerConfig`.

The guard reads the controller package's source (ast, every module): a setting's name (a
field of ControllerConfig) may not be a parameter with a default, a class field with a
default, or the key of a `.get(key, fallback)` / `getattr(obj, key, fallback)` anywhere but
in ControllerConfig itself; and the message that refuses a bad value of a setting ("'key'
must ...") is written in one module. A planted duplicate of each kind is caught."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import re
import shutil
from pathlib import Path

from sqs_cosim.controller import config as config_module
from sqs_cosim.controller.adaptive_controller import SqsAdaptiveController
from sqs_cosim.controller.config import ControllerConfig

PACKAGE = Path(config_module.__file__).resolve().parent
SETTINGS = frozenset(f.name for f in dataclasses.fields(ControllerConfig) if f.name != "origin")


def _defaulted_parameters(node: ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda) -> list[ast.arg]:
    args = node.args
    positional = args.posonlyargs + args.args
    return (positional[len(positional) - len(args.defaults):]
            + [a for a, d in zip(args.kwonlyargs, args.kw_defaults) if d is not None])


def second_defaults(package: Path) -> list[str]:
    """Every place in `package` that gives a controller setting a value of its own."""
    found = []
    for file in sorted(package.rglob("*.py")):
        where = file.relative_to(package)
        for node in ast.walk(ast.parse(file.read_text(), str(file))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                for arg in _defaulted_parameters(node):
                    if arg.arg in SETTINGS:
                        found.append(f"{where}:{arg.lineno}: parameter '{arg.arg}' has a default")
            elif isinstance(node, ast.ClassDef):
                if node.name == "ControllerConfig" and file.name == "config.py":
                    continue  # the one home
                for statement in node.body:
                    targets = ([statement.target] if isinstance(statement, ast.AnnAssign) and statement.value
                               else statement.targets if isinstance(statement, ast.Assign) else [])
                    for target in targets:
                        if isinstance(target, ast.Name) and target.id in SETTINGS:
                            found.append(f"{where}:{statement.lineno}: {node.name}.{target.id} has a default")
            elif isinstance(node, ast.Call):
                func, args = node.func, node.args
                keyed = (isinstance(func, ast.Attribute) and func.attr in ("get", "setdefault", "pop")
                         and len(args) == 2) or (isinstance(func, ast.Name) and func.id == "getattr"
                                                 and len(args) == 3)
                key = args[-2] if keyed else None
                if isinstance(key, ast.Constant) and key.value in SETTINGS:
                    found.append(f"{where}:{node.lineno}: '{key.value}' has a fallback value")
    return found


def refusals(package: Path) -> dict[str, set[str]]:
    """Setting -> the modules of `package` with a message "'setting' must ..." (a check)."""
    found: dict[str, set[str]] = {}
    for file in sorted(package.rglob("*.py")):
        for node in ast.walk(ast.parse(file.read_text(), str(file))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                for key in re.findall(r"'(\w+)' must", node.value):
                    if key in SETTINGS:
                        found.setdefault(key, set()).add(str(file.relative_to(package)))
    return found


def checked_twice(package: Path) -> dict[str, set[str]]:
    return {key: modules for key, modules in refusals(package).items() if len(modules) > 1}


def test_no_controller_setting_is_defaulted_outside_the_config():
    assert second_defaults(PACKAGE) == []


def test_no_controller_setting_is_checked_in_two_modules():
    assert checked_twice(PACKAGE) == {}
    assert "config.py" in refusals(PACKAGE)["theta_bound_factor"]  # the guard does see the checks


def test_the_guards_catch_a_planted_duplicate(tmp_path):
    package = shutil.copytree(PACKAGE, tmp_path / "controller", ignore=shutil.ignore_patterns("__pycache__"))
    with open(package / "law.py", "a") as handle:
        handle.write("\n\ndef stepped(x, dt_s=0.01):\n    return x\n\n\n"
                     "@dataclasses.dataclass(frozen=True)\nclass Other:\n    e_modification: float = 0.0\n\n\n"
                     "def gain(table):\n    return table.get('adaptation_gain', 2000.0)\n")
    with open(package / "fast.py", "a") as handle:
        handle.write("\n\ndef check(factor):\n    if factor < 1:\n"
                     "        raise ValueError(\"controller: 'theta_bound_factor' must be >= 1\")\n")
    found = second_defaults(package)
    assert [line.split(": ", 1)[1] for line in found] == [
        "parameter 'dt_s' has a default", "Other.e_modification has a default",
        "'adaptation_gain' has a fallback value"], found
    assert all(line.startswith("law.py:") for line in found)
    assert checked_twice(package) == {"theta_bound_factor": {"config.py", "fast.py"}}


def test_the_controller_takes_its_settings_whole():
    """No setting is a parameter of the controller: it takes the validated config."""
    assert list(inspect.signature(SqsAdaptiveController).parameters) == [
        "design", "nominal", "config", "trajectory", "theta_hat0"]


def _documented_defaults() -> dict[str, object]:
    """The defaults in brackets of config.py's docstring table, by key."""
    text = config_module.__doc__.split("Keys of the table", 1)[1].split("Every error", 1)[0]
    entries = re.split(r"\n    (?=\w)", "\n" + text.split("\n", 1)[1])
    words = {"true": True, "false": False, "absent": None, '""': "", "inf": math.inf}
    defaults = {}
    for entry in filter(str.strip, entries):
        names = [n.strip() for n in re.match(r"([\w, ]+?)(?:\s{2,}|\n|$)", entry.strip()).group(1).split(",")]
        values = [v.strip() for v in re.findall(r"\[([^\[\]]*)\]\s*$", entry.strip())[0].split(",")]
        assert len(values) == len(names), entry
        for name, value in zip(names, values):
            defaults[name] = words[value] if value in words else (
                value.strip('"') if value.startswith('"') else float(value))
    return defaults


def test_the_config_docstring_states_the_defaults_the_config_has():
    documented = _documented_defaults()
    assert documented.keys() == SETTINGS
    config = ControllerConfig()
    for name, value in documented.items():
        assert getattr(config, name) == value, name

