"""The plant FMUs' shared FMI instance layer (fmus/plant/fmi_instance.c), called through ctypes
on the built binaries: NULL arrays, pointers and instances, foreign and damaged FMU states, a
state that becomes non-finite. fmpy never passes NULL, so these calls go to the C functions
directly; every refusal must return Error (3 in both standards) and log one exact line.
"""

from __future__ import annotations

import ctypes
import random
import re
import struct
import zipfile
from ctypes import (
    CFUNCTYPE,
    POINTER,
    byref,
    c_bool,
    c_char_p,
    c_double,
    c_int,
    c_size_t,
    c_uint,
    c_void_p,
)
from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description

from sqs_cosim.plant.build import binary_dirs

VERSIONS = (2, 3)
OK, ERROR = 0, 3
STATE = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")

_LOGGER2 = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
_ALLOCATE2 = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
_FREE2 = CFUNCTYPE(None, c_void_p)
_LOGGER3 = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)
_LIBC = ctypes.CDLL(None)


class _Callbacks2(ctypes.Structure):
    _fields_ = [("logger", _LOGGER2), ("allocateMemory", _ALLOCATE2), ("freeMemory", _FREE2),
                ("stepFinished", c_void_p), ("componentEnvironment", c_void_p)]


def _c_function(name: str, kind):
    return ctypes.cast(ctypes.cast(getattr(_LIBC, name), c_void_p), kind)


@pytest.fixture(scope="module")
def binaries(plant_fmus, tmp_path_factory) -> dict[int, tuple[Path, str, dict[str, int]]]:
    """{version: (shared library, GUID, {variable name: value reference})}."""
    out = {}
    for version in VERSIONS:
        folder = tmp_path_factory.mktemp(f"fmi{version}_binary")
        with zipfile.ZipFile(plant_fmus[version]) as fmu:
            so = Path(fmu.extract(f"binaries/{binary_dirs()[version]}/sqs_plant.so", folder))
        md = read_model_description(str(plant_fmus[version]))
        out[version] = (so, md.guid, {v.name: v.valueReference for v in md.modelVariables})
    return out


class Plant:
    """One instance of the plant library through ctypes, every log line kept in `messages`."""

    def __init__(self, so: Path, guid: str, vrs: dict[str, int], version: int):
        self.lib = ctypes.CDLL(str(so))
        self.version = version
        self.vrs = vrs
        self.messages: list[tuple[int, str, str]] = []
        self.t = 0.0
        self.p = f"fmi{version}"
        if version == 2:
            self._logger = _LOGGER2(self._log2)
            self._callbacks = _Callbacks2(self._logger, _c_function("calloc", _ALLOCATE2),
                                          _c_function("free", _FREE2), None, None)
            instantiate = self.lib.fmi2Instantiate
            instantiate.restype = c_void_p
            instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, POINTER(_Callbacks2), c_int, c_int]
            self.c = instantiate(b"plant", 1, guid.encode(), b"", byref(self._callbacks), 0, 0)
        else:
            self._logger = _LOGGER3(self._log3)
            instantiate = self.lib.fmi3InstantiateCoSimulation
            instantiate.restype = c_void_p
            instantiate.argtypes = [c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_bool, c_bool, c_void_p,
                                    c_size_t, c_void_p, _LOGGER3, c_void_p]
            self.c = instantiate(b"plant", guid.encode(), b"", False, False, False, False, None, 0, None,
                                 self._logger, None)
        assert self.c, self.log_text()

    def _log2(self, env, name, status, category, message):
        # The FMI 2 logger's message is a printf format: the FMU doubles every '%'.
        self.messages.append((status, category.decode(), message.decode().replace("%%", "%")))

    def _log3(self, env, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def log_text(self) -> str:
        return "\n".join(text for _, _, text in self.messages)

    def last(self) -> str:
        return self.messages[-1][2] if self.messages else "(nothing logged)"

    def call(self, name: str, *args, argtypes):
        """fmi<version><name>(instance, *args); `argtypes` are those after the instance."""
        function = getattr(self.lib, self.p + name)
        function.restype = c_int
        function.argtypes = [c_void_p, *argtypes]
        return function(self.c, *args)

    # life cycle
    def initialize(self, **values) -> Plant:
        if self.version == 2:
            assert self.call("SetupExperiment", 0, 0.0, 0.0, 0, 0.0,
                             argtypes=[c_int, c_double, c_double, c_int, c_double]) == OK
            assert self.call("EnterInitializationMode", argtypes=[]) == OK
        else:
            assert self.call("EnterInitializationMode", False, 0.0, 0.0, False, 0.0,
                             argtypes=[c_bool, c_double, c_double, c_bool, c_double]) == OK
        self.set_reals(**values)
        assert self.call("ExitInitializationMode", argtypes=[]) == OK, self.last()
        return self

    def do_step(self, dt: float) -> int:
        if self.version == 2:
            status = self.call("DoStep", self.t, dt, 1, argtypes=[c_double, c_double, c_int])
        else:
            flags = [c_bool() for _ in range(3)]
            last = c_double()
            status = self.call("DoStep", self.t, dt, True, *[byref(f) for f in flags], byref(last),
                               argtypes=[c_double, c_double, c_bool, c_void_p, c_void_p, c_void_p, c_void_p])
        if status == OK:
            self.t += dt
        return status

    # values
    @property
    def real(self) -> str:
        return "Real" if self.version == 2 else "Float64"

    def _vr_array(self, names):
        return (c_uint * len(names))(*[self.vrs[n] for n in names])

    def _get_set(self, name, vr, nvr, values, n_values):
        if self.version == 2:
            return self.call(name, vr, nvr, values, argtypes=[c_void_p, c_size_t, c_void_p])
        return self.call(name, vr, nvr, values, n_values, argtypes=[c_void_p, c_size_t, c_void_p, c_size_t])

    def set_reals(self, **values) -> int:
        names = list(values)
        return self._get_set("Set" + self.real, self._vr_array(names), len(names),
                             (c_double * len(names))(*values.values()), len(names))

    def get_reals(self, *names) -> list[float]:
        out = (c_double * len(names))()
        assert self._get_set("Get" + self.real, self._vr_array(names), len(names), out, len(names)) == OK, self.last()
        return list(out)

    # FMU state
    def get_state(self) -> c_void_p:
        state = c_void_p()
        assert self.call("GetFMUstate" if self.version == 2 else "GetFMUState", byref(state),
                         argtypes=[c_void_p]) == OK, self.last()
        return state

    def state_name(self, name: str) -> str:
        """An FMI 3 name of the FMU-state API in this version ("fmi3GetFMUState" -> "fmi2GetFMUstate")."""
        if self.version == 3:
            return name
        return name.replace("fmi3", "fmi2").replace("FMUState", "FMUstate").replace("Deserialize", "DeSerialize")

    def state_call(self, name: str, *args, argtypes):
        return self.call(self.state_name(name), *args, argtypes=argtypes)

    def serialize(self, state) -> bytes:
        size = c_size_t()
        assert self.state_call("SerializedFMUStateSize", state, byref(size), argtypes=[c_void_p, c_void_p]) == OK
        blob = ctypes.create_string_buffer(size.value)
        assert self.state_call("SerializeFMUState", state, blob, size, argtypes=[c_void_p, c_void_p, c_size_t]) == OK
        return blob.raw

    def deserialize(self, blob: bytes) -> tuple[int, c_void_p]:
        state = c_void_p()
        status = self.state_call("DeserializeFMUState", blob, len(blob), byref(state),
                                 argtypes=[c_char_p, c_size_t, c_void_p])
        return status, state

    def free_state(self, state) -> int:
        return self.state_call("FreeFMUState", byref(state), argtypes=[c_void_p])

    def close(self) -> None:
        if self.c:
            free = getattr(self.lib, self.p + "FreeInstance")
            free.argtypes, free.restype = [c_void_p], None
            free(self.c)
            self.c = None


@pytest.fixture
def open_c_plant(binaries):
    plants: list[Plant] = []

    def factory(version: int) -> Plant:
        plant = Plant(*binaries[version], version)
        plants.append(plant)
        return plant

    yield factory
    for plant in plants:
        plant.close()


# ----------------------------------------------------------------------------- the API, from the headers

HEADERS = Path(fmpy.__file__).parent / "c-code"
_SCALARS = {
    "size_t": c_size_t, "fmi2Real": c_double, "fmi3Float64": c_double, "fmi2Boolean": c_int,
    "fmi3Boolean": c_bool, "fmi2StatusKind": c_int, "fmi3ValueReference": c_uint,
    "fmi2Component": c_void_p, "fmi3Instance": c_void_p,
}


def _parameter(declaration: str) -> tuple[str | None, object, bool]:
    """(name, ctypes type, is a pointer) of one parameter of a prototype."""
    words = re.sub(r"[\[\]*]", " ", declaration).replace("const ", " ").split()
    pointer = "*" in declaration or "[]" in declaration or words[0] in ("fmi2FMUstate", "fmi3FMUState")
    name = words[1] if len(words) > 1 else None  # fmi2SerializeFMUstate's array has no name
    if pointer:
        return name, c_void_p, True
    assert words[0] in _SCALARS, f"no ctypes type for {declaration!r}"
    return name, _SCALARS[words[0]], False


def instance_functions(version: int) -> dict[str, list[tuple[str | None, object, bool]]]:
    """Every fmi<version> function whose first parameter is the instance, with its parameters."""
    text = re.sub(r"/\*.*?\*/", "", (HEADERS / f"fmi{version}FunctionTypes.h").read_text(), flags=re.DOTALL)
    out = {}
    for match in re.finditer(rf"typedef\s+fmi{version}Status\s+(fmi{version}\w+)TYPE\s*\(([^)]*)\)\s*;", text):
        parameters = [_parameter(" ".join(p.split())) for p in match.group(2).split(",")]
        if parameters[0][1] is c_void_p and not parameters[0][2]:  # the instance
            out[match.group(1)] = parameters[1:]
    assert len(out) == (40 if version == 2 else 70)  # all but version, instantiate, free
    return out


def _arguments(parameters, pointer, count):
    """Arguments for `parameters`: pointer(name) for each pointer, `count` for sizes, 0 else."""
    out = []
    for name, kind, is_pointer in parameters:
        out.append(pointer(name) if is_pointer else count if kind is c_size_t else kind(0).value)
    return out


def call_raw(plant: Plant, instance, name: str, parameters, pointer=lambda name: None, count=1) -> int:
    function = getattr(plant.lib, name)
    function.restype = c_int
    function.argtypes = [c_void_p, *[kind for _, kind, _ in parameters]]
    return function(instance, *_arguments(parameters, pointer, count))


# ----------------------------------------------------------------------------- NULL instance and arguments

@pytest.mark.parametrize("version", VERSIONS)
def test_every_function_refuses_a_null_instance(open_c_plant, version):
    plant = open_c_plant(version)
    buffer = ctypes.create_string_buffer(64)
    for name, parameters in instance_functions(version).items():
        for pointer in (lambda _: None, lambda _: ctypes.addressof(buffer)):
            assert call_raw(plant, None, name, parameters, pointer) == ERROR, name
    free = getattr(plant.lib, f"fmi{version}FreeInstance")
    free.argtypes, free.restype = [c_void_p], None
    free(None)
    assert plant.messages == []  # nothing to log through


def test_fmi2_instantiate_without_callbacks_gives_no_instance(open_c_plant, binaries):
    plant = open_c_plant(2)
    instantiate = plant.lib.fmi2Instantiate
    assert instantiate(b"plant", 1, binaries[2][1].encode(), b"", None, 0, 0) is None


# The functions that check their pointers (the rest are unsupported and never read them).
CHECKED = {
    2: {"fmi2SetDebugLogging", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
        "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate",
        "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
        "fmi2DeSerializeFMUstate", "fmi2GetRealStatus", "fmi2GetBooleanStatus"},
    3: {"fmi3SetDebugLogging", "fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState",
        "fmi3SerializedFMUStateSize", "fmi3SerializeFMUState", "fmi3DeserializeFMUState", "fmi3DoStep"}
    | {f"fmi3{way}{kind}" for way in ("Get", "Set")
       for kind in ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
                    "UInt64", "Boolean", "String", "Binary", "Clock")},
}


@pytest.mark.parametrize("version", VERSIONS)
def test_every_null_pointer_argument_is_an_error_naming_it(open_c_plant, version):
    plant = open_c_plant(version).initialize()
    named = set()
    for name, parameters in instance_functions(version).items():
        pointers = [p for p in parameters if p[2]]
        if not pointers:
            continue
        plant.messages.clear()
        assert call_raw(plant, plant.c, name, parameters) == ERROR, name
        assert len(plant.messages) == 1, (name, plant.messages)
        status, category, text = plant.messages[0]
        assert (status, category) == (ERROR, "logStatusError")
        if text.startswith(f"{name} is not supported ("):
            continue
        state_argument = "FMUstate" if version == 2 else "FMUState"
        first = pointers[0][0] or state_argument
        assert text == f"{name}: argument {first} is NULL"
        named.add(name)
    assert named == CHECKED[version]
    assert plant.do_step(0.01) == OK  # nothing was disturbed


def _get_set_names(version: int) -> list[str]:
    kinds = (("Real", "Integer", "Boolean", "String") if version == 2 else
             ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
              "Boolean", "String", "Binary", "Clock"))
    return [f"fmi{version}{way}{kind}" for way in ("Get", "Set") for kind in kinds]


@pytest.mark.parametrize("version, name", [(v, n) for v in VERSIONS for n in _get_set_names(v)])
def test_get_and_set_check_both_arrays(open_c_plant, version, name):
    plant = open_c_plant(version).initialize()
    parameters = instance_functions(version)[name]
    vr_name, values_name = ("vr", "value") if version == 2 else ("valueReferences", "values")
    vr = (c_uint * 1)(plant.vrs["thruster_cmd_1"])
    buffer = ctypes.create_string_buffer(64)

    def pointer_but(missing):
        return lambda arg: None if arg == missing else ctypes.addressof(vr if arg == vr_name else buffer)

    for missing in (vr_name, values_name):
        plant.messages.clear()
        assert call_raw(plant, plant.c, name, parameters, pointer_but(missing)) == ERROR
        assert [m[2] for m in plant.messages] == [f"{name}: argument {missing} is NULL"]
    plant.messages.clear()
    assert call_raw(plant, plant.c, name, parameters, lambda _: None) == ERROR  # (c, NULL, 1, NULL)
    assert [m[2] for m in plant.messages] == [f"{name}: argument {vr_name} is NULL"]
    # No values: NULL arrays are legal.
    plant.messages.clear()
    assert call_raw(plant, plant.c, name, parameters, lambda _: None, count=0) == OK
    assert plant.messages == []


@pytest.mark.parametrize("version", VERSIONS)
def test_do_step_and_state_outputs_must_be_given(open_c_plant, version):
    plant = open_c_plant(version).initialize()
    state = plant.get_state()
    size = c_size_t()
    assert plant.state_call("SerializedFMUStateSize", state, None, argtypes=[c_void_p, c_void_p]) == ERROR
    assert plant.last() == f"{plant.state_name('fmi3SerializedFMUStateSize')}: argument size is NULL"
    assert plant.state_call("SerializedFMUStateSize", state, byref(size), argtypes=[c_void_p, c_void_p]) == OK
    blob = ctypes.create_string_buffer(size.value)
    assert plant.state_call("SerializeFMUState", state, None, size, argtypes=[c_void_p, c_void_p, c_size_t]) == ERROR
    assert plant.last() == f"{plant.state_name('fmi3SerializeFMUState')}: argument serializedState is NULL"
    assert plant.state_call("SerializeFMUState", state, blob, size.value - 1,
                            argtypes=[c_void_p, c_void_p, c_size_t]) == ERROR
    assert plant.last() == (f"{plant.state_name('fmi3SerializeFMUState')}: size {size.value - 1} is too small; "
                            f"a state needs {size.value} bytes")
    assert plant.state_call("DeserializeFMUState", blob, size, None, argtypes=[c_void_p, c_size_t, c_void_p]) == ERROR
    assert plant.last() == f"{plant.state_name('fmi3DeserializeFMUState')}: argument {plant.state_name('FMUState')} is NULL"
    assert plant.free_state(state) == OK and state.value is None
    assert plant.free_state(state) == OK  # *state == NULL: nothing to free
    if version == 3:
        outputs = [c_bool(), c_bool(), c_bool(), c_double()]
        names = ("eventHandlingNeeded", "terminateSimulation", "earlyReturn", "lastSuccessfulTime")
        for k, missing in enumerate(names):
            args = [None if j == k else byref(o) for j, o in enumerate(outputs)]
            assert plant.call("DoStep", 0.0, 0.01, True, *args,
                              argtypes=[c_double, c_double, c_bool] + [c_void_p] * 4) == ERROR
            assert plant.last() == f"fmi3DoStep: argument {missing} is NULL"
        assert plant.get_reals("time") == [0.0]  # refused before stepping
    else:
        assert plant.call("GetRealStatus", 2, None, argtypes=[c_int, c_void_p]) == ERROR  # fmi2LastSuccessfulTime
        assert plant.last() == "fmi2GetRealStatus: argument value is NULL"
    assert plant.do_step(0.01) == OK


# ----------------------------------------------------------------------------- foreign and damaged FMU states

def _foreign_memory(size: int = 4096):
    data = random.Random(20240611).randbytes(size)
    assert data[:4] != b"PSQS"
    return ctypes.create_string_buffer(data, size)


@pytest.mark.parametrize("version", VERSIONS)
def test_a_foreign_fmu_state_is_refused(open_c_plant, version):
    plant = open_c_plant(version).initialize(u0=0.5)
    assert plant.do_step(0.01) == OK
    before = plant.get_reals(*STATE, "time")
    foreign = _foreign_memory()
    address = ctypes.addressof(foreign)
    arg = plant.state_name("FMUState")
    why = "is not a state of this FMU (no sqs_plant state tag)"

    assert plant.state_call("SetFMUState", address, argtypes=[c_void_p]) == ERROR
    assert plant.last() == f"{plant.state_name('fmi3SetFMUState')}: {arg} {why}"
    size = c_size_t()
    assert plant.state_call("SerializedFMUStateSize", address, byref(size), argtypes=[c_void_p, c_void_p]) == ERROR
    assert plant.last() == f"{plant.state_name('fmi3SerializedFMUStateSize')}: {arg} {why}"
    blob = ctypes.create_string_buffer(8192)
    assert plant.state_call("SerializeFMUState", address, blob, 8192, argtypes=[c_void_p, c_void_p, c_size_t]) == ERROR
    assert plant.last() == f"{plant.state_name('fmi3SerializeFMUState')}: {arg} {why}"
    pointer = c_void_p(address)
    assert plant.state_call("GetFMUState", byref(pointer), argtypes=[c_void_p]) == ERROR  # not ours to overwrite
    assert plant.last() == f"{plant.state_name('fmi3GetFMUState')}: *{arg} {why}"
    assert plant.free_state(pointer) == ERROR  # not ours to free
    assert plant.last() == f"{plant.state_name('fmi3FreeFMUState')}: *{arg} {why}"
    assert pointer.value == address
    assert plant.get_reals(*STATE, "time") == before  # the instance is untouched and still steps
    assert plant.do_step(0.01) == OK


def _layout(blob: bytes, guid: str) -> dict[str, int]:
    """Offsets in a serialized state (= the in-memory snapshot): tag, size, GUID, mode."""
    assert blob[:4] == b"PSQS" and struct.unpack_from("<I", blob, 4)[0] == len(blob)
    guid_at = blob.index(guid.encode() + b"\0")
    return {"size": 4, "guid": guid_at, "mode": guid_at + 64}


def _changed(blob: bytes, offset: int, new: bytes) -> bytes:
    return blob[:offset] + new + blob[offset + len(new):]


@pytest.mark.parametrize("version", VERSIONS)
def test_a_tampered_snapshot_in_memory_is_refused(open_c_plant, binaries, version):
    plant = open_c_plant(version).initialize()
    state = plant.get_state()
    blob = plant.serialize(state)
    at = _layout(blob, binaries[version][1])
    n = len(blob)
    function, arg = plant.state_name("fmi3SetFMUState"), plant.state_name("FMUState")
    cases = [
        (_changed(blob, at["size"], struct.pack("<I", n - 8)), f"size {n - 8}, expected {n}"),
        (_changed(blob, at["guid"] + 1, b"0" if blob[at["guid"] + 1:at["guid"] + 2] != b"0" else b"1"),
         "GUID of another build"),
        (_changed(blob, at["mode"], struct.pack("<i", 4)), "invalid mode 4"),  # the Error mode
        (_changed(blob, at["mode"], struct.pack("<i", 99)), "invalid mode 99"),
    ]
    for data, why in cases:
        memory = ctypes.create_string_buffer(data, n)
        assert plant.state_call("SetFMUState", ctypes.addressof(memory), argtypes=[c_void_p]) == ERROR
        assert plant.last() == f"{function}: {arg} is not a state of this FMU ({why})"
    intact = ctypes.create_string_buffer(blob, n)  # the same layout, untouched: accepted
    assert plant.state_call("SetFMUState", ctypes.addressof(intact), argtypes=[c_void_p]) == OK
    assert plant.free_state(state) == OK


@pytest.mark.parametrize("version", VERSIONS)
def test_deserialize_refuses_a_wrong_size_or_damaged_blob(open_c_plant, version):
    plant = open_c_plant(version).initialize(u0=0.3)
    assert plant.do_step(0.01) == OK
    state = plant.get_state()
    blob = plant.serialize(state)
    n = len(blob)
    function = plant.state_name("fmi3DeserializeFMUState")
    middle = n // 2
    cases = [
        (blob[:-1], f"size {n - 1}, expected {n}"),
        (blob + b"\0", f"size {n + 1}, expected {n}"),
        (b"\0" * 16, f"size 16, expected {n}"),
        (_changed(blob, middle, bytes([blob[middle] ^ 0x01])), "checksum mismatch"),
        (_changed(blob, n - 1, bytes([blob[n - 1] ^ 0x80])), "checksum mismatch"),
        (_changed(blob, 0, b"X"), "no sqs_plant state tag"),
        (bytes(_foreign_memory(n)), "no sqs_plant state tag"),
    ]
    for data, why in cases:
        status, restored = plant.deserialize(data)
        assert status == ERROR and restored.value is None
        assert plant.last() == f"{function}: the bytes are not a state of this FMU ({why})"
    status, restored = plant.deserialize(blob)
    assert status == OK, plant.last()
    expected = plant.get_reals(*STATE, "time")
    assert plant.do_step(0.01) == OK
    assert plant.state_call("SetFMUState", restored, argtypes=[c_void_p]) == OK
    assert plant.get_reals(*STATE, "time") == expected
    assert plant.serialize(restored) == blob  # the round trip is exact, checksum included
    for s in (state, restored):
        assert plant.free_state(s) == OK


# ----------------------------------------------------------------------------- a state that becomes non-finite

@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("parameters, inputs", [
    ({}, {"current_n": 1e200}),                         # finite input, quadratic damping overflows
    ({"c_th": 1e300}, {"thruster_cmd_1": 1.0}),         # finite parameter, the thrust overflows
], ids=["huge-current", "huge-thrust-coefficient"])
def test_a_state_that_becomes_non_finite_fails_the_step(open_c_plant, version, parameters, inputs):
    plant = open_c_plant(version).initialize(**parameters)
    assert plant.do_step(0.01) == OK                    # inputs at 0: an ordinary step
    before = plant.get_reals(*STATE, "time")
    assert plant.set_reals(**inputs) == OK
    assert plant.do_step(0.01) == ERROR
    # The velocities feed the positions within an RK4 step: they are checked (and named) first.
    assert plant.last() == f"fmi{version}DoStep: state 'u' became non-finite (NaN) at t = 0.011"
    assert plant.messages[-1][:2] == (ERROR, "logStatusError")
    assert plant.get_reals(*STATE, "time") == before    # the failed substep is not kept
    assert plant.do_step(0.01) == ERROR
    assert plant.last() == f"fmi{version}DoStep called in state Error"


@pytest.mark.parametrize("version", VERSIONS)
def test_the_fmu_ships_the_shared_layer(plant_fmus, version):
    with zipfile.ZipFile(plant_fmus[version]) as fmu:
        names = {n.removeprefix("sources/") for n in fmu.namelist() if n.startswith("sources/")}
    assert {"fmi_instance.c", "fmi_instance.h", f"fmi{version}_plant.c"} <= names
    assert f"fmi{5 - version}_plant.c" not in names
