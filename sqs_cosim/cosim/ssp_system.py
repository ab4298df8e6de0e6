"""A system of FMUs (`sqs_cosim.fmu.ssd.read_system`) stepped as one plant slave.

`SspSystem` steps the system as one co-simulation slave (`FmuSlave`'s interface), every
component at the master's communication step h, with one of two schemes:

* **Gauss-Seidel** (default): the components one after the other in the order of the
  connections (a topological order of the component graph, ties in the SSD's order; in a
  cycle, the first remaining component in the SSD's order goes next and reads the others'
  outputs of the previous communication point). Each component's inputs are set just before
  its doStep, from the system's inputs and from the latest outputs of the components they
  connect from: those already stepped give their outputs at t + h. A component fed by a
  memoryless one (a thruster model) thus sees the forces of the commands held over [t, t + h],
  and the system equals the single FMU it was cut from.
* **Jacobi**: every input set from the outputs at t, then every component stepped (order
  irrelevant, parallelizable); a value crossing a connection lags by one step h.

The coupling error of each scheme, measured against our single plant FMU, is stated in
docs/swapping-fmus.md#systems-of-fmus-ssp.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ConfigError, FmuError
from ..fmu.me_slave import DEFAULT_STEP_S, MeSlave
from ..fmu.slave import REAL_TYPES, FmuSlave
from ..fmu.ssd import SystemDescription, driven_inputs, is_scalar_float64, read_system

SCHEMES = ("gauss-seidel", "jacobi")  # the first is the default (a mapping's ssp_scheme)


class _Block:
    """`RealBlock`'s shape for the system: `values`, addressed by system variable."""

    def __init__(self, names, indices):
        self.names = tuple(names)
        self.count = len(indices)
        self.values = np.zeros(self.count)
        self.index = np.asarray(indices, dtype=int)


class SspSystem:
    """The system as one co-simulation slave (`FmuSlave`'s interface): extract, instantiate,
    initialize, step with the scheme, read, close. `model_description` is the system's own
    (see the module's docstring)."""

    def __init__(self, source: str | Path | SystemDescription, instance_name: str = "plant",
                 scheme: str = SCHEMES[0], model_exchange_step_s: float = DEFAULT_STEP_S):
        if scheme not in SCHEMES:
            raise ConfigError(f"SSP scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
        self.system = source if isinstance(source, SystemDescription) else read_system(source)
        self.path = self.system.path
        self.scheme = scheme
        self.model_description = self.system.model_description
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self._values = np.zeros(len(self.variables))
        for v in self.model_description.modelVariables:  # a driven component input starts at its start
            if v.causality == "input" and v.start is not None and self.system.split(v.name) is not None:
                self._values[v.valueReference] = float(v.start)
        self.slaves = {}
        try:
            for c in self.system.components:
                name = f"{instance_name}.{c.name}"
                self.slaves[c.name] = FmuSlave(c.fmu_path, name) if c.interface == "coSimulation" else \
                    MeSlave(c.fmu_path, name, step_s=model_exchange_step_s)
        except BaseException:
            self.close()
            raise
        self._order = self.system.order() if scheme == "gauss-seidel" else [c.name for c in self.system.components]
        self._bound = False

    def summary(self) -> dict:
        """summary.json's "ssp": the file, the components, the scheme and its order."""
        return self.system.summary(self.scheme)

    def fed_after_step(self, names) -> bool:
        """Whether the components whose outputs `names` are (component.variable) are stepped,
        in a communication step, before every component they feed, so that what those read after
        the step is what the others got during it (Gauss-Seidel, those components first); else
        (Jacobi, or after the others) the others got the values of before the step."""
        if self.scheme != "gauss-seidel":
            return False
        splits = [None if name in self.system.connectors else self.system.split(name) for name in names]
        if not splits or None in splits:  # a system output: copied after the step
            return False
        sources = {split[0] for split in splits}
        fed = {c.end[0] for c in self.system.connections if c.start[0] in sources and c.end[0] is not None} - sources
        return bool(fed) and max(map(self._order.index, sources)) < min(map(self._order.index, fed))

    # -- variables ------------------------------------------------------------------------

    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"{self.path.name} has no connector or component variable '{name}'") from None

    def real_block(self, names) -> _Block:
        names = tuple(names)
        for name in names:
            if self.variable(name).type not in REAL_TYPES:
                raise FmuError(f"{self.path.name}: '{name}' is {self.variable(name).type}, not a float64")
        return _Block(names, [self.variable(n).valueReference for n in names])

    def write(self, block: _Block) -> None:
        self._values[block.index] = block.values

    def read(self, block: _Block) -> np.ndarray:
        block.values[:] = self._values[block.index]
        return block.values

    def get_value(self, name: str):
        split = self.system.split(name) if name not in self.system.connectors else None
        if split is not None:
            return self.slaves[split[0]].get_value(split[1])
        return float(self._values[self.variable(name).valueReference])

    # -- life cycle -----------------------------------------------------------------------

    def _bind(self) -> None:
        """Per component: its inputs (a block, and where each input's value comes from: a
        connection, or for an input nothing connects its own system variable, which the master
        writes) and the outputs the system reads (a block, and the system variables they fill)."""
        vr = {name: v.valueReference for name, v in self.variables.items()}
        self._feeds = {}
        self._outputs = {}
        for name, slave in self.slaves.items():
            component = self.system.by_name[name]
            incoming = [c for c in self.system.connections if c.end[0] == name
                        and component.variables[c.end[1]].causality == "input"]
            free = driven_inputs(self.system, component)  # fed by the master through the mapping
            sources = np.array([vr[c.start[1] if c.start[0] is None else f"{c.start[0]}.{c.start[1]}"]
                                for c in incoming] + [vr[f"{name}.{i}"] for i in free], dtype=int)
            factors = np.array([c.factor for c in incoming] + [1.0] * len(free))
            offsets = np.array([c.offset for c in incoming] + [0.0] * len(free))
            inputs = [c.end[1] for c in incoming] + free
            self._feeds[name] = (slave.real_block(inputs), sources, factors, offsets)
            # Outputs of other types (Float32, integers, Boolean, arrays) are not the master's to read.
            outputs = [v.name for v in component.model_description.modelVariables
                       if v.causality == "output" and is_scalar_float64(v)]
            targets = [vr[f"{name}.{o}"] for o in outputs]
            self._outputs[name] = (slave.real_block(outputs), np.array(targets, dtype=int))
        # system outputs: copied from the component outputs they connect to
        links = [(vr[c.end[1]], vr[f"{c.start[0]}.{c.start[1]}"], c.factor, c.offset)
                 for c in self.system.connections if c.end[0] is None]
        self._system_outputs = tuple(np.array(column, dtype=float if i > 1 else int)
                                     for i, column in enumerate(zip(*links))) if links else None
        self._bound = True

    def _collect(self, name: str) -> None:
        block, targets = self._outputs[name]
        self._values[targets] = self.slaves[name].read(block)

    def _publish(self) -> None:
        if self._system_outputs is not None:
            targets, sources, factors, offsets = self._system_outputs
            self._values[targets] = factors * self._values[sources] + offsets

    def _inputs_of(self, name: str) -> np.ndarray:
        block, sources, factors, offsets = self._feeds[name]
        block.values[:] = factors * self._values[sources] + offsets
        return block.values

    def initialize(self, start_time_s: float = 0.0, start_values=None) -> None:
        """Parameters (the SSD's bindings, then `start_values`: system parameter connectors
        carried along their connections, component.variable directly), then each component's
        initialization in the scheme's order, its inputs from what is known by then."""
        given = dict(self.system.parameters)
        given.update(start_values or {})
        per_component: dict[str, dict] = {c.name: dict(c.parameters) for c in self.system.components}
        for name, value in given.items():
            variable = self.variable(name)
            if name in self.system.connectors:
                if self.system.connectors[name] != "parameter":
                    raise FmuError(f"{self.path.name}: '{name}' is a system {self.system.connectors[name]}; "
                                   "only parameter connectors take values before initialization")
                if not isinstance(value, bool):
                    self._values[variable.valueReference] = float(value)
                for c in self.system.connections:
                    if c.start == (None, name):
                        per_component[c.end[0]][c.end[1]] = value if isinstance(value, bool) else \
                            c.factor * float(value) + c.offset
            else:
                element, inner = self.system.split(name)
                if variable.causality in ("local", "independent") and \
                        self.system.by_name[element].variables[inner].causality in ("input", "independent"):
                    raise FmuError(f"{self.path.name}: '{name}' is fed by the system's connections; set parameters "
                                   "or start values only")
                if variable.causality == "input" and not isinstance(value, bool):  # a driven input's first value
                    self._values[variable.valueReference] = float(value)
                per_component[element][inner] = value
        self._bind()
        for name in self._order:
            block, _, _, _ = self._feeds[name]
            values = dict(zip(block.names, self._inputs_of(name).tolist())) | per_component[name]
            self.slaves[name].initialize(start_time_s, values)
            self._collect(name)
        self._publish()

    def do_step(self, current_time_s: float, step_size_s: float) -> None:
        """One communication step of the system by the scheme."""
        if self.scheme == "jacobi":
            for name in self._order:  # every input from the outputs at t ...
                self._inputs_of(name)
                self.slaves[name].write(self._feeds[name][0])
            for name in self._order:  # ... then every component steps
                self.slaves[name].do_step(current_time_s, step_size_s)
            for name in self._order:
                self._collect(name)
        else:
            for name in self._order:  # each with the latest outputs, t + h from those already stepped
                self._inputs_of(name)
                self.slaves[name].write(self._feeds[name][0])
                self.slaves[name].do_step(current_time_s, step_size_s)
                self._collect(name)
        self._publish()

    def close(self) -> None:
        for slave in getattr(self, "slaves", {}).values():
            slave.close()
        if hasattr(self, "system"):
            self.system.close()

    def __enter__(self) -> "SspSystem":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
