"""The baseline stepping loops the benchmarks measure against, over one FMU at a fixed step.
Each is called with a number of steps and carries on from where the last call ended (an
FMU's time must stay continuous)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Sequence

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from sqs_cosim.fmu.slave import FmuSlave


class FmpyListLoop:
    """fmpy's list-based setReal / doStep / getReal: how most fmpy users step an FMU."""

    def __init__(self, path: Path, inputs: Sequence[str], values: Sequence[float],
                 outputs: Sequence[str], step_s: float):
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self._unzip = tempfile.mkdtemp(prefix="bench-fmpy-")
        extract(str(path), unzipdir=self._unzip)
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzip,
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmpy")
        self._fmu.instantiate()
        self._fmu.setupExperiment(startTime=0.0)
        self._fmu.enterInitializationMode()
        self._fmu.exitInitializationMode()
        self._in_vr, self._out_vr = [vr[n] for n in inputs], [vr[n] for n in outputs]
        self._values = [float(v) for v in values]
        self._step_s = step_s
        self._steps = 0

    def __call__(self, n: int) -> None:
        fmu, step_s = self._fmu, self._step_s
        for i in range(self._steps, self._steps + n):
            fmu.setReal(self._in_vr, self._values)
            fmu.doStep(i * step_s, step_s)
            fmu.getReal(self._out_vr)
        self._steps += n

    def close(self) -> None:
        self._fmu.terminate()
        self._fmu.freeInstance()
        self._fmu.freeLibrary()
        shutil.rmtree(self._unzip, ignore_errors=True)


class FmuSlaveLoop:
    """Our FmuSlave written, stepped and read directly: the cheapest stepping from Python."""

    def __init__(self, path: Path, inputs: Sequence[str], values: Sequence[float],
                 outputs: Sequence[str], step_s: float):
        self._slave = FmuSlave(path, "bare")
        self._slave.initialize()
        self._in, self._out = self._slave.real_block(inputs), self._slave.real_block(outputs)
        self._in.values[:] = values
        self._step_s = step_s
        self._steps = 0

    def __call__(self, n: int) -> None:
        slave, step_s = self._slave, self._step_s
        for i in range(self._steps, self._steps + n):
            slave.write(self._in)
            slave.do_step(i * step_s, step_s)
            slave.read(self._out)
        self._steps += n

    def close(self) -> None:
        self._slave.close()
