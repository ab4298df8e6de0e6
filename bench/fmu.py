"""python -m bench fmu: cost of one plant step (8 inputs set, doStep of 10 ms with 1 ms RK4
substeps, every real output read) on the project's stepping path against fmpy's list-based
setReal/doStep/getReal of the same FMU, in the same run."""

from __future__ import annotations

import shutil
import tempfile

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from sqs_cosim.plant.build import ensure_plant_fmu
from sqs_cosim.plant.slave import FmuSlave

from .timing import alternate, report

STEP_S = 0.01
TARGET_RATIO = 0.4


def run(rounds: int, steps: int) -> int:
    path = ensure_plant_fmu(2)
    md = read_model_description(str(path))
    inputs = [f"thruster_cmd_{k}" for k in range(1, 9)]
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    commands = np.array([0.2, 0.2, -0.2, -0.2, 0.0, 0.0, 0.0, 0.0])  # steady surge, a little pitch

    ours = FmuSlave(path, "ours")
    ours.initialize()
    in_block, out_block = ours.real_block(inputs), ours.real_block(outputs)
    in_block.values[:] = commands
    ours_time = [0.0, 0]  # [start time, steps taken]: time = k * dt, never accumulated

    unzip = tempfile.mkdtemp(prefix="bench-fmu-")
    extract(str(path), unzipdir=unzip)
    fmpy_slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmpy")
    fmpy_slave.instantiate()
    fmpy_slave.setupExperiment(startTime=0.0)
    fmpy_slave.enterInitializationMode()
    fmpy_slave.exitInitializationMode()
    in_vr, out_vr = [vr[n] for n in inputs], [vr[n] for n in outputs]
    command_list = commands.tolist()
    fmpy_steps = [0]

    def project_path(n: int) -> None:
        k = ours_time[1]
        for i in range(k, k + n):
            ours.write(in_block)
            ours.do_step(i * STEP_S, STEP_S)
            ours.read(out_block)
        ours_time[1] = k + n

    def fmpy_list_path(n: int) -> None:
        k = fmpy_steps[0]
        for i in range(k, k + n):
            fmpy_slave.setReal(in_vr, command_list)
            fmpy_slave.doStep(i * STEP_S, STEP_S)
            fmpy_slave.getReal(out_vr)
        fmpy_steps[0] = k + n

    try:
        figures = alternate(
            {"fmpy list-based setReal/doStep/getReal": fmpy_list_path, "sqs-cosim FmuSlave (ctypes buffers)": project_path},
            rounds, steps,
        )
    finally:
        ours.close()
        fmpy_slave.terminate()
        fmpy_slave.freeInstance()
        fmpy_slave.freeLibrary()
        shutil.rmtree(unzip, ignore_errors=True)
    ok = report(f"bench fmu: {len(inputs)} inputs, doStep {STEP_S * 1e3:g} ms (1 ms RK4 substeps), "
                f"{len(outputs)} outputs; median of {rounds} rounds x {steps} steps",
                figures, "fmpy list-based setReal/doStep/getReal", TARGET_RATIO)
    return 0 if ok else 1
