"""A model-exchange FMU (FMI 2.0 or 3.0) stepped like a co-simulation slave by our own
fixed-step integrator: classical RK4 with the inputs held over the communication step, at a
fixed internal step (`step_s`, 1 ms by default, the same as our plant FMU's), ending with a
shorter substep when the communication step is not a multiple of it.

Why ours: fmpy 0.3.32 no longer ships its co-simulation wrapper (`fmpy.util.add_cswrapper`),
and a fixed-step integrator keeps runs deterministic (same config, same bits). It has no
event handling, so an FMU with event indicators is refused at load.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model

from ..errors import FmuError
from .archive import MODEL_EXCHANGE_EVENTS, event_indicator_count
from .slave import FmuSlave

DEFAULT_STEP_S = 1e-3  # the internal step, as our plant FMU's
MIN_STEP_S = 1e-5  # below it a long run would take hours of RK4 steps (1e-12 s: it never ends)
_STEP_RELATIVE_TOLERANCE = 1e-9  # a remainder within this of 0 or h is float noise (as in the C plant)


def split_step(step_s: float, h: float) -> tuple[int, float]:
    """A communication step as n full internal steps of h plus a shorter rest (0 when the
    step is a multiple of h, to within float noise), as the C plant's plant_advance does."""
    n_full = math.floor(step_s / h)
    rest = step_s - n_full * h
    if rest > h * (1.0 - _STEP_RELATIVE_TOLERANCE):
        n_full += 1
        rest = step_s - n_full * h
    if abs(rest) <= h * _STEP_RELATIVE_TOLERANCE:
        rest = 0.0
    return int(n_full), rest


class MeSlave(FmuSlave):
    INTERFACE = "modelExchange"
    INTERFACE_TEXT = "model-exchange"
    FMPY_CLASSES = {2: FMU2Model, 3: FMU3Model}

    def __init__(self, fmu_path: str | Path, instance_name: str = "instance", step_s: float = DEFAULT_STEP_S,
                 debug_logging: bool = False):
        if not step_s >= MIN_STEP_S:
            raise FmuError(f"model-exchange integrator step must be at least {MIN_STEP_S:g} s, got {step_s}")
        self.step_s = step_s
        super().__init__(fmu_path, instance_name, debug_logging)
        try:
            events = event_indicator_count(self.model_description)
            if events:
                raise FmuError(MODEL_EXCHANGE_EVENTS.format(name=self.path.name, n=events))
            self.n_states = len(self.model_description.derivatives)
            self._x = np.zeros(self.n_states)
            self._dx = np.zeros(self.n_states)
            self._x_pointer = self._x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
            self._dx_pointer = self._dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        except BaseException:
            self.close()
            raise

    def initialize(self, start_time_s: float = 0.0, start_values=None) -> None:
        super().initialize(start_time_s, start_values)
        fmu = self._fmu
        # Event mode after initialization: settle the discrete states, then integrate.
        if self.fmi_version == 2:
            for _ in range(100):
                more, terminate, *_ = self._guarded("fmi2NewDiscreteStates", fmu.newDiscreteStates)
                if terminate:
                    raise FmuError(f"{self.path.name} asked to terminate at initialization")
                if not more:
                    break
        else:
            for _ in range(100):
                more, terminate, *_ = self._guarded("fmi3UpdateDiscreteStates", fmu.updateDiscreteStates)
                if terminate:
                    raise FmuError(f"{self.path.name} asked to terminate at initialization")
                if not more:
                    break
        self._guarded("enterContinuousTimeMode", fmu.enterContinuousTimeMode)
        self._states()
        self._time = start_time_s

    def _bind_hot_path(self) -> None:
        functions = self._fmu._functions
        self._component = self._fmu.component
        v = self.fmi_version
        self._c_set = functions["fmi2SetReal" if v == 2 else "fmi3SetFloat64"]
        self._c_get = functions["fmi2GetReal" if v == 2 else "fmi3GetFloat64"]
        self._c_set_time = functions["fmi2SetTime" if v == 2 else "fmi3SetTime"]
        self._c_set_states = functions["fmi2SetContinuousStates" if v == 2 else "fmi3SetContinuousStates"]
        self._c_get_states = functions["fmi2GetContinuousStates" if v == 2 else "fmi3GetContinuousStates"]
        self._c_derivatives = functions["fmi2GetDerivatives" if v == 2 else "fmi3GetContinuousStateDerivatives"]
        self._c_completed = functions["fmi2CompletedIntegratorStep" if v == 2 else "fmi3CompletedIntegratorStep"]
        if v == 2:
            self._enter_event = ctypes.c_int()
            self._terminate_flag = ctypes.c_int()
        else:
            self._enter_event = ctypes.c_bool()
            self._terminate_flag = ctypes.c_bool()

    def _check(self, function: str, status: int) -> None:
        if status >= 2:
            self._raise(function, status)

    def _states(self) -> None:
        self._check("getContinuousStates", self._c_get_states(self._component, self._x_pointer, self.n_states))

    def _derivative(self, time_s: float, x: np.ndarray) -> np.ndarray:
        self._check("setTime", self._c_set_time(self._component, time_s))
        self._x[:] = x
        self._check("setContinuousStates", self._c_set_states(self._component, self._x_pointer, self.n_states))
        self._check("getDerivatives", self._c_derivatives(self._component, self._dx_pointer, self.n_states))
        return self._dx.copy()

    def _rk4(self, t: float, h: float) -> None:
        x = self._x.copy()
        k1 = self._derivative(t, x)
        k2 = self._derivative(t + 0.5 * h, x + 0.5 * h * k1)
        k3 = self._derivative(t + 0.5 * h, x + 0.5 * h * k2)
        k4 = self._derivative(t + h, x + h * k3)
        self._set(t + h, x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
        status = self._c_completed(self._component, True, ctypes.byref(self._enter_event),
                                   ctypes.byref(self._terminate_flag))
        self._check("completedIntegratorStep", status)
        if self._enter_event.value or self._terminate_flag.value:
            raise FmuError(f"{self.path.name} asked for an event or to terminate at t = {t + h:g} s; "
                           "sqs-cosim's model-exchange integrator has no event handling")

    def _set(self, time_s: float, x: np.ndarray) -> None:
        self._check("setTime", self._c_set_time(self._component, time_s))
        self._x[:] = x
        self._check("setContinuousStates", self._c_set_states(self._component, self._x_pointer, self.n_states))

    def do_step(self, current_time_s: float, step_size_s: float) -> None:
        """Integrate from `current_time_s` by `step_size_s`, inputs as last written."""
        h = self.step_s
        n_full, rest = split_step(step_size_s, h)
        self._states()  # the FMU may have changed its states at an input change
        for i in range(n_full):
            self._rk4(current_time_s + i * h, h)
        if rest > 0.0:
            self._rk4(current_time_s + n_full * h, rest)
        self._time = current_time_s + step_size_s
