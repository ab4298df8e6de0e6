"""What can be told about an FMU file before running it: is it an FMU, which FMI version and
interface, is there a binary for this platform, does it export every FMI function fmpy binds.

Each failure is one sentence (an FmuError for the first, or the list for `fmu check`), so a
user learns "no binary for linux64" rather than a ctypes traceback.
"""

from __future__ import annotations

import ctypes
import tempfile
import zipfile
from pathlib import Path

from ..errors import FmuError
from .unpack import ArchiveLimits, open_archive, read_member

INTERFACES = ("coSimulation", "modelExchange")
DESCRIPTION = "modelDescription.xml"
MODEL_EXCHANGE_EVENTS = (
    "{name} is a model-exchange-only FMU with {n} event indicator(s): sqs-cosim's fixed-step "
    "integrator runs only event-free models, and fmpy's co-simulation wrapper "
    "(fmpy.util.add_cswrapper) is not available in this fmpy")


def event_indicator_count(model_description) -> int:
    return int(getattr(model_description, "numberOfEventIndicators", 0) or 0)


def check_archive(path: Path) -> str | None:
    """The fmiVersion of an existing zip with a top-level modelDescription.xml, or FmuError."""
    if not path.exists():
        raise FmuError(f"no such FMU: {path}")
    if not zipfile.is_zipfile(path):
        raise FmuError(f"{path} is not an FMU (not a zip archive)")
    with open_archive(path, path.name, ArchiveLimits.from_environment(), DESCRIPTION) as archive:
        if DESCRIPTION not in archive.namelist():
            raise FmuError(f"{path} is not an FMU (no modelDescription.xml at its top level)")
        return _fmi_version(read_member(archive, DESCRIPTION, path.name), path.name)


def read_description(path: str | Path):
    """The modelDescription of an FMI 2.0 or 3.0 FMU at `path`; FmuError saying what is wrong."""
    from fmpy import read_model_description

    path = Path(path)
    version = check_archive(path)
    if version is not None and not version.startswith(("2.", "3.")):
        raise FmuError(f"{path.name} is an FMI {version} FMU; sqs-cosim runs FMI 2.0 and 3.0 FMUs "
                       "(export it as FMI 2.0 or 3.0)")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises bare Exceptions for malformed descriptions
        raise FmuError(f"cannot read the modelDescription.xml of {path}: {exc}") from None
    if not md.fmiVersion.startswith(("2.", "3.")):
        raise FmuError(f"{path.name} is an FMI {md.fmiVersion} FMU; sqs-cosim runs FMI 2.0 and 3.0 FMUs "
                       "(export it as FMI 2.0 or 3.0)")
    return md


def run_validation_problems(path: str | Path) -> list[str]:
    """What fmpy's reader refuses when it loads the FMU to run it (`FmuSlave`: the XML schema
    and the checks `read_model_description` makes by default), one line each."""
    from fmpy import read_model_description
    from fmpy.model_description import ValidationError

    try:
        read_model_description(str(path), validate=True)
    except ValidationError as exc:
        return [str(p) for p in exc.problems]
    except Exception as exc:  # fmpy raises bare Exceptions for schema failures
        return [str(exc).replace("\n", " ")]
    return []


def validation_findings(path: str | Path) -> tuple[list[str], list[str]]:
    """(errors, warnings) of fmpy's validator: errors are what a run refuses
    (`run_validation_problems`), warnings the validator's further findings (variable names,
    the model structure, paths), which do not stop a run."""
    from fmpy.validation import validate_fmu

    errors = run_validation_problems(path)
    warnings = [str(p) for p in validate_fmu(str(path)) if str(p) not in errors]
    return errors, warnings


def _fmi_version(xml: bytes, name: str) -> str | None:
    """The fmiVersion attribute, read before fmpy parses the file by that version's schema
    (None: the XML does not parse, which fmpy's reader then explains); FmuError without one."""
    import xml.etree.ElementTree as ElementTree

    try:
        version = ElementTree.fromstring(xml).get("fmiVersion")
    except ElementTree.ParseError:
        return None
    if not version:
        raise FmuError(f"{name}: its modelDescription.xml has no fmiVersion attribute; an FMI 2.0 or 3.0 FMU "
                       "declares it on <fmiModelDescription>")
    return version


def interface_of(md) -> str:
    """'coSimulation' when the FMU has it (stepped by the FMU itself), else 'modelExchange'."""
    for interface in INTERFACES:
        if getattr(md, interface, None) is not None:
            return interface
    raise FmuError(f"{md.modelName} has neither a co-simulation nor a model-exchange interface")


def _platform_dir(md) -> str:
    from fmpy import platform, platform_tuple

    return platform if md.fmiVersion.startswith("2.") else platform_tuple


def binary_name(md, interface: str) -> str:
    from fmpy import sharedLibraryExtension

    identifier = getattr(md, interface).modelIdentifier
    return f"binaries/{_platform_dir(md)}/{identifier}{sharedLibraryExtension}"


def required_functions(md, interface: str) -> list[str]:
    """Every FMI function fmpy binds for this version and interface (it binds them all at load)."""
    from fmpy.fmi2 import FMU2Model, FMU2Slave
    from fmpy.fmi3 import FMU3Model, FMU3Slave

    version = 2 if md.fmiVersion.startswith("2.") else 3
    cls = {(2, "coSimulation"): FMU2Slave, (2, "modelExchange"): FMU2Model,
           (3, "coSimulation"): FMU3Slave, (3, "modelExchange"): FMU3Model}[(version, interface)]
    prefix = f"fmi{version}"
    return sorted(name for name in dir(cls) if name.startswith(prefix) and callable(getattr(cls, name)))


def binary_problems(path: str | Path, md, interface: str) -> list[str]:
    """Platform-binary problems, one sentence each: missing binary, unloadable, missing functions."""
    path = Path(path)
    name = binary_name(md, interface)
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        if name not in names:
            present = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
            return [f"{path.name} has no binary for this platform: {name} is missing"
                    + (f" (it has binaries for: {', '.join(present)})" if present else " (it has no binaries)")]
        with tempfile.TemporaryDirectory(prefix="sqs-cosim-check-") as tmp:
            library = Path(tmp) / Path(name).name
            library.write_bytes(archive.read(name))
            try:
                dll = ctypes.CDLL(str(library))
            except OSError as exc:
                return [f"{path.name}: cannot load {name}: {exc}"]
            missing = [f for f in required_functions(md, interface) if not hasattr(dll, f)]
    if missing:
        return [f"{path.name}: {name} does not export the FMI function"
                f"{'s' if len(missing) > 1 else ''} {', '.join(missing)}"]
    return []


def preflight(path: str | Path, validate: bool = False):
    """(modelDescription, interface) of a runnable FMU, or FmuError with the first problem.
    `validate`: also what fmpy's reader refuses when the FMU is loaded to run
    (`run_validation_problems`), so a check before any process starts says it."""
    md = read_description(path)
    interface = interface_of(md)
    events = event_indicator_count(md)
    if interface == "modelExchange" and events:
        raise FmuError(MODEL_EXCHANGE_EVENTS.format(name=Path(path).name, n=events))
    problems = binary_problems(path, md, interface)
    if problems:
        raise FmuError(problems[0])
    if validate:
        problems = run_validation_problems(path)
        if problems:
            raise FmuError(f"{Path(path).name}: invalid modelDescription.xml: {problems[0]}"
                           + (f" ({len(problems) - 1} more: run 'sqs-cosim fmu check {path}')" if len(problems) > 1
                              else ""))
    return md, interface
