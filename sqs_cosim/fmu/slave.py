"""One FMI 2.0 or 3.0 co-simulation FMU instance, stepped through preallocated buffers.

fmpy loads the library and binds every FMI function; this class keeps fmpy for the rare
calls (instantiation, parameters, FMU state) and calls the bound C functions directly on
the hot path (set inputs, doStep, get outputs) with value-reference arrays built once and
numpy arrays shared with ctypes, which costs a fraction of fmpy's list-based calls
(see `python -m bench fmu`). Every failing call raises `FmuError` carrying the FMU's last
log line, so a user sees why the FMU refused ("input thruster_cmd_3 is NaN").
"""

from __future__ import annotations

import collections
import ctypes
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave

from ..errors import FmuError
from .archive import check_archive
from .unpack import ArchiveLimits, extract_archive

_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_FIRST_FAILING_STATUS = 2  # Discard and worse stop the co-simulation
REAL_TYPES = {"Real", "Float64", "Float32"}
_INTEGER_TYPES = {"Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Enumeration"}
_LOG_LINES_KEPT = 50


def _text(value: bytes | None) -> str:
    return value.decode("utf-8", "replace") if value else ""


class RealBlock:
    """A fixed set of float64 variables addressed by value reference.

    `values` is a numpy array whose memory ctypes passes to the FMU: write inputs into it
    before `FmuSlave.write`, read outputs from it after `FmuSlave.read`.
    """

    def __init__(self, names: Sequence[str], value_references: Sequence[int]):
        self.names = tuple(names)
        self.count = len(value_references)
        self._vr = (ctypes.c_uint32 * self.count)(*value_references)
        self.values = np.zeros(self.count)
        self._pointer = self.values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def extraction_prefix() -> str:
    """The name an FMU's extracted folder starts with: it carries the process id, so that a
    process about to end without closing its FMUs (a hung sweep case) can find its own."""
    return f"sqs-cosim-fmu-{os.getpid()}-"


def remove_extractions_of_this_process() -> None:
    """Remove the extracted folders of this process's FMUs (for a process that is about to
    end without closing them: the FMU is not called, its files only unlinked)."""
    for folder in Path(tempfile.gettempdir()).glob(extraction_prefix() + "*"):
        shutil.rmtree(folder, ignore_errors=True)


class FmuSlave:
    """A co-simulation FMU: extract, instantiate, initialize, step, read, close.

    Use as a context manager, or call `close()`; it removes the extracted folder.
    """

    # The FMI interface this class drives, and fmpy's class for it per FMI version
    # (`me_slave.MeSlave` drives model exchange with the same buffers).
    INTERFACE = "coSimulation"
    INTERFACE_TEXT = "co-simulation"
    FMPY_CLASSES = {2: FMU2Slave, 3: FMU3Slave}

    def __init__(self, fmu_path: str | Path, instance_name: str = "instance", debug_logging: bool = False):
        path = Path(fmu_path).resolve()  # fmpy changes directory while loading: absolute paths only
        limits = ArchiveLimits.from_environment()
        if path.is_file():  # else fmpy's reader says what is wrong
            check_archive(path)  # its directory and fmiVersion, before fmpy reads any of it
        try:
            self.model_description = read_model_description(str(path))
        except Exception as exc:  # fmpy raises bare Exceptions for malformed FMUs
            raise FmuError(f"cannot read {path}: {exc}") from None
        self.path = path
        self.fmi_version = int(self.model_description.fmiVersion.split(".")[0])
        if self.fmi_version not in (2, 3):
            raise FmuError(f"{path.name} is an FMI {self.model_description.fmiVersion} FMU; "
                           "sqs-cosim runs FMI 2.0 and 3.0 FMUs")
        if getattr(self.model_description, self.INTERFACE) is None:
            raise FmuError(f"{path.name} has no {self.INTERFACE_TEXT} interface")
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self.log_lines: collections.deque[str] = collections.deque(maxlen=_LOG_LINES_KEPT)
        self._unzip_dir = tempfile.mkdtemp(prefix=extraction_prefix())
        self._instantiated = False
        self._closed = False
        try:
            extract_archive(path, Path(self._unzip_dir), path.name, limits)
            kwargs = dict(
                guid=self.model_description.guid,
                unzipDirectory=self._unzip_dir,
                modelIdentifier=getattr(self.model_description, self.INTERFACE).modelIdentifier,
                instanceName=instance_name,
            )
            try:
                self._fmu = self.FMPY_CLASSES[self.fmi_version](**kwargs)
            except Exception as exc:  # fmpy: OSError from dlopen, AttributeError for a missing FMI function
                raise FmuError(f"cannot load the binary of {path.name}: {exc}") from None
            self._instantiate(debug_logging)
        except BaseException:
            self.close()
            raise
        self._bind_hot_path()

    # -- life cycle -----------------------------------------------------------------------

    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        self.log_lines.append(f"[{label}] {_text(category)}: {_text(message)}")

    def _instantiate(self, debug_logging: bool) -> None:
        if self.fmi_version == 2:
            from fmpy import calloc, free
            from fmpy.logging import addLoggerProxy

            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(
                lambda env, name, status, category, message: self._log(status, category, message)
            )
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(callbacks))  # formats the FMU's printf-style varargs
            self._callbacks = callbacks  # kept alive: the FMU holds pointers into it
            self._guarded("fmi2Instantiate", lambda: self._fmu.instantiate(callbacks=callbacks, loggingOn=debug_logging))
        else:
            self._guarded(
                "fmi3InstantiateCoSimulation",
                lambda: self._fmu.instantiate(
                    loggingOn=debug_logging,
                    logMessage=lambda env, status, category, message: self._log(status, category, message),
                ),
            )
        self._instantiated = True

    def initialize(self, start_time_s: float = 0.0, start_values: dict[str, float | int | bool] | None = None) -> None:
        """Set parameters and start values, then run the FMU's initialization."""
        self.start_time_s = start_time_s
        if self.fmi_version == 2:
            self._guarded("fmi2SetupExperiment", lambda: self._fmu.setupExperiment(startTime=start_time_s))
            self._guarded("fmi2EnterInitializationMode", self._fmu.enterInitializationMode)
        else:
            self._guarded("fmi3EnterInitializationMode", lambda: self._fmu.enterInitializationMode(startTime=start_time_s))
        if start_values:
            self.set_values(start_values)
        self._guarded("exitInitializationMode", self._fmu.exitInitializationMode)

    def close(self) -> None:
        """Terminate, free the instance and the library, remove the extracted files."""
        if self._closed:
            return
        self._closed = True
        fmu = getattr(self, "_fmu", None)
        if fmu is not None:
            if self._instantiated:
                try:
                    fmu.terminate()
                except Exception:
                    pass  # an FMU in its error state may refuse to terminate; free it anyway
                try:
                    fmu.freeInstance()
                except Exception:
                    pass
            try:
                fmu.freeLibrary()
            except Exception:
                pass
        shutil.rmtree(self._unzip_dir, ignore_errors=True)

    def __enter__(self) -> "FmuSlave":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- errors ---------------------------------------------------------------------------

    def last_log_line(self) -> str:
        return self.log_lines[-1] if self.log_lines else "(the FMU logged nothing)"

    def _raise(self, function: str, status: int) -> None:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        raise FmuError(f"{self.path.name}: {function} returned {label}: {self.last_log_line()}")

    def _guarded(self, function: str, call):
        """Run an fmpy call, turning its exceptions into FmuError with the FMU's log line."""
        try:
            return call()
        except FMICallException as exc:
            self._raise(function, exc.status)
        except FmuError:
            raise
        except Exception as exc:  # fmpy raises bare Exceptions, e.g. "Failed to instantiate model"
            raise FmuError(f"{self.path.name}: {function} failed: {exc}; {self.last_log_line()}") from None

    # -- variables ------------------------------------------------------------------------

    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"{self.path.name} has no variable '{name}'") from None

    def real_block(self, names: Iterable[str]) -> RealBlock:
        names = tuple(names)
        for name in names:
            if self.variable(name).type not in ("Real", "Float64"):
                raise FmuError(f"{self.path.name}: variable '{name}' is {self.variable(name).type}, not a float64")
        return RealBlock(names, [self.variable(n).valueReference for n in names])

    def set_values(self, values: dict[str, float | int | bool]) -> None:
        """Set variables of any type by name (the slow path: parameters, start values)."""
        for name, value in values.items():
            var = self.variable(name)
            vr = [var.valueReference]
            if var.type in REAL_TYPES:
                call = self._fmu.setReal if self.fmi_version == 2 else (
                    self._fmu.setFloat64 if var.type == "Float64" else self._fmu.setFloat32)
                self._guarded(f"set {name}", lambda: call(vr, [float(value)]))
            elif var.type in _INTEGER_TYPES:
                call = self._fmu.setInteger if self.fmi_version == 2 else getattr(
                    self._fmu, "set" + ("Int32" if var.type == "Enumeration" else var.type))
                self._guarded(f"set {name}", lambda: call(vr, [int(value)]))
            elif var.type == "Boolean":
                self._guarded(f"set {name}", lambda: self._fmu.setBoolean(vr, [bool(value)]))
            else:
                raise FmuError(f"{self.path.name}: cannot set '{name}' of type {var.type}")

    def get_value(self, name: str) -> float | int | bool:
        """Read one variable of any type by name (the slow path)."""
        var = self.variable(name)
        vr = [var.valueReference]
        if var.type in REAL_TYPES:
            call = self._fmu.getReal if self.fmi_version == 2 else (
                self._fmu.getFloat64 if var.type == "Float64" else self._fmu.getFloat32)
            return float(self._guarded(f"get {name}", lambda: call(vr))[0])
        if var.type in _INTEGER_TYPES:
            call = self._fmu.getInteger if self.fmi_version == 2 else getattr(
                self._fmu, "get" + ("Int32" if var.type == "Enumeration" else var.type))
            return int(self._guarded(f"get {name}", lambda: call(vr))[0])
        if var.type == "Boolean":
            return bool(self._guarded(f"get {name}", lambda: self._fmu.getBoolean(vr))[0])
        raise FmuError(f"{self.path.name}: cannot read '{name}' of type {var.type}")

    def get_state(self):
        """A snapshot of the FMU's whole state (FMI's get FMU state; an FMU that cannot: FmuError)."""
        if self.fmi_version == 2:
            return self._guarded("fmi2GetFMUstate", self._fmu.getFMUstate)
        return self._guarded("fmi3GetFMUState", self._fmu.getFMUState)

    def set_state(self, state) -> None:
        """Put the FMU back to a snapshot of `get_state` (its time too)."""
        if self.fmi_version == 2:
            self._guarded("fmi2SetFMUstate", lambda: self._fmu.setFMUstate(state))
        else:
            self._guarded("fmi3SetFMUState", lambda: self._fmu.setFMUState(state))

    # -- hot path -------------------------------------------------------------------------

    def _bind_hot_path(self) -> None:
        functions = self._fmu._functions  # fmpy's ctypes bindings, with argtypes set
        self._component = self._fmu.component
        if self.fmi_version == 2:
            self._c_set = functions["fmi2SetReal"]
            self._c_get = functions["fmi2GetReal"]
            self._c_step = functions["fmi2DoStep"]
        else:
            self._c_set = functions["fmi3SetFloat64"]
            self._c_get = functions["fmi3GetFloat64"]
            self._c_step = functions["fmi3DoStep"]
            self._event_needed = ctypes.c_bool()
            self._terminate = ctypes.c_bool()
            self._early_return = ctypes.c_bool()
            self._last_time = ctypes.c_double()

    def write(self, block: RealBlock) -> None:
        """Send `block.values` to the FMU."""
        if self.fmi_version == 2:
            status = self._c_set(self._component, block._vr, block.count, block._pointer)
        else:
            status = self._c_set(self._component, block._vr, block.count, block._pointer, block.count)
        if status >= _FIRST_FAILING_STATUS:
            self._raise("setReal" if self.fmi_version == 2 else "setFloat64", status)

    def read(self, block: RealBlock) -> np.ndarray:
        """Fill `block.values` from the FMU and return it."""
        if self.fmi_version == 2:
            status = self._c_get(self._component, block._vr, block.count, block._pointer)
        else:
            status = self._c_get(self._component, block._vr, block.count, block._pointer, block.count)
        if status >= _FIRST_FAILING_STATUS:
            self._raise("getReal" if self.fmi_version == 2 else "getFloat64", status)
        return block.values

    def do_step(self, current_time_s: float, step_size_s: float) -> None:
        """Advance the FMU from `current_time_s` by `step_size_s`."""
        if self.fmi_version == 2:
            status = self._c_step(self._component, current_time_s, step_size_s, 1)
        else:
            status = self._c_step(
                self._component, current_time_s, step_size_s, True,
                ctypes.byref(self._event_needed), ctypes.byref(self._terminate),
                ctypes.byref(self._early_return), ctypes.byref(self._last_time),
            )
        if status >= _FIRST_FAILING_STATUS:
            self._raise("doStep", status)
