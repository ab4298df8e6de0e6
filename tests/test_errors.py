"""Every exception type lives in sqs_cosim/errors.py, and docs/design.md's table lists each with
the built-in it also is: read from the code (ast), so neither can drift from the other."""

from __future__ import annotations

import ast
import builtins
import re
from pathlib import Path

import pytest
from test_layers import ROOT, source_modules

from sqs_cosim import errors

ERRORS_FILE = ROOT / "sqs_cosim" / "errors.py"
DESIGN = ROOT / "docs" / "design.md"


def exception_classes(file: Path, known: set[str]) -> dict[str, list[str]]:
    """The classes of `file` that derive from a built-in exception or from a name in `known`
    (the exceptions defined so far), each with its base names."""
    found = {}
    for node in ast.walk(ast.parse(file.read_text(), str(file))):
        if isinstance(node, ast.ClassDef):
            bases = [b.id if isinstance(b, ast.Name) else b.attr for b in node.bases
                     if isinstance(b, (ast.Name, ast.Attribute))]
            if any(b in known or isinstance(getattr(builtins, b, None), type)
                   and issubclass(getattr(builtins, b), BaseException) for b in bases):
                found[node.name] = bases
    return found


def documented() -> dict[str, str]:
    """docs/design.md's table of typed errors: type -> the built-in (or parent) it also is."""
    rows = re.findall(r"^\| `(\w+)` \| `(\w+)` \|", DESIGN.read_text(), flags=re.MULTILINE)
    return dict(rows)


def test_every_exception_class_is_defined_in_errors_py():
    known = set(exception_classes(ERRORS_FILE, set()))
    elsewhere = []
    for name, file in sorted(source_modules().items()):
        if file != ERRORS_FILE:
            elsewhere += [f"{name}.{cls}" for cls in exception_classes(file, known)]
    assert elsewhere == [], "define these in sqs_cosim/errors.py and import them from there"


def test_the_scan_sees_an_exception_defined_elsewhere(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("from ..errors import FmuError\nclass A(FmuError):\n    pass\nclass B(OSError):\n"
                      "    pass\nclass C:\n    pass\n")
    assert exception_classes(module, {"FmuError"}) == {"A": ["FmuError"], "B": ["OSError"]}


def test_docs_list_every_error_with_what_else_it_is():
    classes = {name: cls for name, cls in vars(errors).items()
               if isinstance(cls, type) and issubclass(cls, BaseException) and cls.__module__ == errors.__name__}
    table = documented()
    assert sorted(table) == sorted(classes)
    for name, also in table.items():
        parent = getattr(errors, also, None) or getattr(builtins, also)
        assert issubclass(classes[name], parent), f"{name} is documented as a {also}"


@pytest.mark.parametrize("name", ["ConfigError", "FmuError", "LinkError", "RecorderError"])
def test_user_errors_are_sqs_cosim_errors(name):
    assert issubclass(getattr(errors, name), errors.SqsCosimError)
