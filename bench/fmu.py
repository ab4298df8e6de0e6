"""python -m bench fmu: cost of one plant step (8 inputs set, doStep of 10 ms with 1 ms RK4
substeps, every real output read) on the project's stepping path against fmpy's list-based
setReal/doStep/getReal of the same FMU, in the same run."""

from __future__ import annotations

from fmpy import read_model_description

from sqs_cosim.plant.build import ensure_plant_fmu

from .loops import FmpyListLoop, FmuSlaveLoop
from .timing import alternate, report

STEP_S = 0.01
TARGET_RATIO = 0.4
FMPY = "fmpy list-based setReal/doStep/getReal"
OURS = "sqs-cosim FmuSlave (ctypes buffers)"


def run(rounds: int, steps: int) -> int:
    path = ensure_plant_fmu(2)
    md = read_model_description(str(path))
    inputs = [f"thruster_cmd_{k}" for k in range(1, 9)]
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    commands = [0.2, 0.2, -0.2, -0.2, 0.0, 0.0, 0.0, 0.0]  # steady surge, a little pitch

    ours = FmuSlaveLoop(path, inputs, commands, outputs, STEP_S)
    fmpy_loop = FmpyListLoop(path, inputs, commands, outputs, STEP_S)
    try:
        figures = alternate({FMPY: fmpy_loop, OURS: ours}, rounds, steps)
    finally:
        ours.close()
        fmpy_loop.close()
    ok = report(f"bench fmu: {len(inputs)} inputs, doStep {STEP_S * 1e3:g} ms (1 ms RK4 substeps), "
                f"{len(outputs)} outputs; median of {rounds} rounds x {steps} steps",
                figures, FMPY, TARGET_RATIO)
    return 0 if ok else 1
