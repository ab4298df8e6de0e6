"""A pythonfmu3 (FMI 3.0 co-simulation) component with outputs of the types sqs-cosim does not
read: an Int32, a Boolean, a Float64 array of 3, and a Float64 the test turns into a Float32 in
its modelDescription (as the Reference-FMUs' Feedthrough has one). Unconnected in an SSP, they
must not stop the system; mapped, the mapping check names their type and dimensions."""

import numpy as np
from pythonfmu3 import Boolean, Dimension, Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability, Int32


class OddOutputs(Fmi3Slave):
    author = "sqs-cosim tests"
    description = "outputs of every type the master does not read"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.count = 0
        self.flag = False
        self.vector = np.zeros(3)
        self.single = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Int32("count", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete))
        self.register_variable(Boolean("flag", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete))
        self.register_variable(Float64("vector", causality=Fmi3Causality.output, dimensions=[Dimension(start="3")]))
        self.register_variable(Float64("single", causality=Fmi3Causality.output))

    def do_step(self, current_time, step_size):
        self.count += 1
        self.flag = not self.flag
        self.vector = self.vector + step_size
        self.single = current_time + step_size
        return True
